//! Rendering conditions on the built-in Town 02: the reference condition keeps the `fixed`
//! world's bytes, and every field of a drawn condition visibly changes the picture.

use image::GrayImage;

use super::{Condition, RenderSettings, Renderer};
use crate::env::ViewSet;
use crate::map::{CameraPose, Map};
use crate::viewstore::view_hash;

/// xxh3 of all 32 Town 02 views (691x256, default settings) concatenated, node after node,
/// as the renderer drew them before conditions had any effect besides the camera offsets.
const TOWN02_REFERENCE_HASH: u64 = 0xd276_2fbc_f84a_0a83;
/// The same for other settings (a 320x120 image, 90 degrees, camera 2 m high, town seed 7),
/// so the pin covers more than the default lens.
const TOWN02_SMALL_REFERENCE_HASH: u64 = 0x207d_5581_c282_672b;

fn town02() -> (Map, Vec<CameraPose>) {
    let map = Map::load("builtin:town02").expect("built-in map loads");
    let poses = map.nodes.iter().map(|n| n.pose.expect("town02 nodes have poses")).collect();
    (map, poses)
}

fn concat(views: &[GrayImage]) -> Vec<u8> {
    views.iter().flat_map(|v| v.as_raw().iter().copied()).collect()
}

#[test]
fn the_reference_condition_renders_the_fixed_world_unchanged() {
    let (map, poses) = town02();
    let s = RenderSettings::default();
    let views = ViewSet::load(&map, s.height, s.width, &s).expect("views render");
    let all: Vec<u8> = (0..views.len()).flat_map(|n| views.view(n).iter().copied()).collect();
    let r = Renderer::new(map.geometry.as_ref().unwrap(), &s);
    let direct: Vec<GrayImage> = poses.iter().map(|p| r.render(p, &Condition::reference())).collect();
    assert_eq!(all, concat(&direct), "render_views and Renderer::render agree");
    println!("town02 reference hash {:#018x}", view_hash(&all));
    assert_eq!(view_hash(&all), TOWN02_REFERENCE_HASH);
}

#[test]
fn the_reference_condition_keeps_its_bytes_under_other_settings() {
    let (map, poses) = town02();
    let s = RenderSettings { width: 320, height: 120, fov_deg: 90.0, camera_height_m: 2.0, seed: 7 };
    let r = Renderer::new(map.geometry.as_ref().unwrap(), &s);
    let views: Vec<GrayImage> = poses.iter().map(|p| r.render(p, &Condition::reference())).collect();
    let h = view_hash(&concat(&views));
    println!("town02 small reference hash {h:#018x}");
    assert_eq!(h, TOWN02_SMALL_REFERENCE_HASH);
}

/// Milliseconds per 691x256 view of Town 02 under the reference condition and under drawn
/// conditions (run with `--ignored --nocapture`, release build).
#[test]
#[ignore]
fn render_cost() {
    let (map, poses) = town02();
    let r = Renderer::new(map.geometry.as_ref().unwrap(), &RenderSettings::default());
    let time = |conditions: &dyn Fn(usize) -> Condition| {
        let rounds = 8;
        let started = std::time::Instant::now();
        for round in 0..rounds {
            for (i, p) in poses.iter().enumerate() {
                std::hint::black_box(r.render(p, &conditions(round * poses.len() + i)));
            }
        }
        started.elapsed().as_secs_f64() * 1e3 / (rounds * poses.len()) as f64
    };
    let reference = time(&|_| Condition::reference());
    let drawn = time(&|i| Condition::draw(i as u64, &[]));
    println!("reference {reference:.2} ms/view, drawn {drawn:.2} ms/view, ratio {:.2}", drawn / reference);
}
