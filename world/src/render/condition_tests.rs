//! Rendering conditions on the built-in Town 02: the reference condition keeps the `fixed`
//! world's bytes, and every field of a drawn condition visibly changes the picture.

use image::GrayImage;

use super::{Condition, Family, RenderSettings, Renderer};
use crate::env::ViewSet;
use crate::map::{CameraPose, Map};
use crate::hash::view_hash;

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

fn renderer(map: &Map) -> Renderer {
    Renderer::new(map.geometry.as_ref().unwrap(), &RenderSettings::default())
}

/// Mean absolute difference of two images, grey levels.
fn mean_abs_diff(a: &GrayImage, b: &GrayImage) -> f32 {
    let sum: u64 = a.as_raw().iter().zip(b.as_raw()).map(|(&x, &y)| u64::from(x.abs_diff(y))).sum();
    sum as f32 / a.as_raw().len() as f32
}

/// Mean and standard deviation of the rows `rows` of an image.
fn row_stats(img: &GrayImage, rows: std::ops::Range<u32>) -> (f32, f32) {
    let values: Vec<f32> =
        rows.flat_map(|y| (0..img.width()).map(move |x| (x, y))).map(|(x, y)| img.get_pixel(x, y)[0] as f32).collect();
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / values.len() as f32;
    (mean, var.sqrt())
}

/// Every fourth Town 02 node: all kinds of view (straight roads, T-junctions, corners) at a
/// quarter of the cost.
const SAMPLE_NODES: [usize; 8] = [0, 4, 8, 12, 16, 20, 24, 28];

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
    for family in super::Family::ALL {
        let ms = time(&|i| Condition::draw(i as u64, &[family]));
        println!("  {:<8} {ms:.2} ms/view, ratio {:.2}", family.name(), ms / reference);
    }
}

#[test]
fn drawn_conditions_of_every_family_render_the_same_bytes_every_time() {
    let (map, poses) = town02();
    let (a, b) = (renderer(&map), renderer(&map));
    for family in Family::ALL {
        for seed in 0..3 {
            let c = Condition::draw(seed, &[family]);
            for node in [0, 9, 21] {
                let first = a.render(&poses[node], &c);
                assert_eq!(first, a.render(&poses[node], &c), "{} seed {seed} node {node}", family.name());
                assert_eq!(first, b.render(&poses[node], &c), "a second renderer of the same town agrees");
                assert_ne!(first, a.render(&poses[node], &Condition::reference()));
            }
        }
    }
}

/// Smallest mean absolute difference between two drawn conditions of one node, over 20 pairs
/// (measured: 11.3 grey levels, node 3; most pairs differ by 25 to 60).
const MIN_PAIR_DIFFERENCE: f32 = 6.0;

#[test]
fn two_drawn_conditions_of_one_place_differ_clearly() {
    let (map, poses) = town02();
    let r = renderer(&map);
    let smallest = (0..20u64)
        .map(|i| {
            let p = &poses[(i as usize * 7) % poses.len()];
            mean_abs_diff(&r.render(p, &Condition::draw(2 * i, &[])), &r.render(p, &Condition::draw(2 * i + 1, &[])))
        })
        .fold(f32::INFINITY, f32::min);
    println!("smallest difference of two drawn conditions: {smallest:.2}");
    assert!(smallest > MIN_PAIR_DIFFERENCE, "{smallest}");
}

#[test]
fn each_field_alone_changes_the_picture() {
    let (map, poses) = town02();
    let r = renderer(&map);
    let reference = Condition::reference();
    // (what changes, the condition, least mean absolute difference to the reference at any of
    // the sampled nodes, in grey levels; the comment has the smallest measured there)
    let cases = [
        ("exposure", Condition { exposure: 1.2, ..reference.clone() }, 10.0), // 20.6
        ("fog", Condition { fog_distance_m: 40.0, ..reference.clone() }, 8.0), // 18.0
        ("wetness", Condition { wetness: 0.8, ..reference.clone() }, 4.0),    // 8.8
        ("noise", Condition { noise: 3.0, ..reference.clone() }, 1.5),        // 2.4
        ("sun", Condition { sun_azimuth_deg: 30.0, sun_elevation_deg: 20.0, ..reference.clone() }, 7.0), // 15.8
        ("overcast", Condition { overcast: 0.9, ..reference.clone() }, 8.0),  // 16.2
        // A drawn family turns on cast shadows (and the sunny side of tree crowns).
        ("cast shadows", Condition { family: Some(Family::Clear), ..reference.clone() }, 1.0), // 2.0
        ("parked cars", Condition { parked_cars: 0.6, seed: 5, ..reference.clone() }, 0.1),    // 0.22
        ("camera", Condition { along_m: 2.0, ..reference.clone() }, 6.0),                      // 13.3
    ];
    let plain: Vec<GrayImage> = SAMPLE_NODES.iter().map(|&n| r.render(&poses[n], &reference)).collect();
    for (what, c, least) in &cases {
        let diffs: Vec<f32> =
            SAMPLE_NODES.iter().zip(&plain).map(|(&n, p)| mean_abs_diff(p, &r.render(&poses[n], c))).collect();
        let (node, smallest) = SAMPLE_NODES.iter().zip(&diffs).min_by(|a, b| a.1.total_cmp(b.1)).unwrap();
        println!("{what}: smallest mean abs diff {smallest:.3} (node {node})");
        assert!(smallest > least, "{what} at node {node}: mean abs diff {smallest:.3} <= {least}");
    }
}

#[test]
fn fog_lowers_the_contrast_of_the_upper_half() {
    let (map, poses) = town02();
    let r = renderer(&map);
    let upper = |node: usize, fog: f32| {
        let img = r.render(&poses[node], &Condition { fog_distance_m: fog, ..Condition::reference() });
        row_stats(&img, 0..img.height() / 2).1
    };
    // Views facing a wall a few metres away keep most of their contrast (measured: node 12
    // keeps 81 %); views down a street lose most of it.
    let mut kept = Vec::new();
    for node in SAMPLE_NODES {
        let (clear, misty, thick) = (upper(node, 170.0), upper(node, 60.0), upper(node, 20.0));
        println!("node {node}: upper-half std {clear:.1} at 170 m, {misty:.1} at 60 m, {thick:.1} at 20 m");
        assert!(
            clear > misty && misty > thick && thick < 0.9 * clear,
            "node {node}: std {clear:.1} {misty:.1} {thick:.1}"
        );
        kept.push(thick / clear);
    }
    let mean_kept = kept.iter().sum::<f32>() / kept.len() as f32;
    assert!(mean_kept < 0.7, "20 m fog keeps {mean_kept:.2} of the contrast on average");
}

#[test]
fn a_wet_road_darkens_the_bottom_rows() {
    let (map, poses) = town02();
    let r = renderer(&map);
    for node in SAMPLE_NODES {
        let bottom = |wetness: f32| {
            let img = r.render(&poses[node], &Condition { wetness, ..Condition::reference() });
            row_stats(&img, img.height() * 4 / 5..img.height()).0
        };
        let (dry, wet) = (bottom(0.0), bottom(0.9));
        assert!(wet < dry - 8.0, "node {node}: bottom rows {dry:.1} dry, {wet:.1} wet");
    }
}

#[test]
fn more_exposure_raises_the_mean_and_noise_follows_the_seed() {
    let (map, poses) = town02();
    let r = renderer(&map);
    let p = &poses[0];
    let mean = |c: &Condition| row_stats(&r.render(p, c), 0..256).0;
    let reference = Condition::reference();
    let (plain, bright) = (mean(&reference), mean(&Condition { exposure: 1.2, ..reference.clone() }));
    assert!(bright > plain + 15.0, "mean {plain:.1} at exposure 1, {bright:.1} at 1.2");
    let noisy = |seed: u64| r.render(p, &Condition { noise: 4.0, seed, ..reference.clone() });
    assert_eq!(noisy(1), noisy(1));
    let d = mean_abs_diff(&noisy(1), &noisy(2));
    // Two independent noises of std 4 differ by 4 * sqrt(2) * sqrt(2 / pi) = 4.5 on average.
    assert!((d - 4.5).abs() < 0.5, "{d}");
}

#[test]
fn parked_cars_never_stand_on_the_road_straight_ahead() {
    let (map, poses) = town02();
    let r = renderer(&map);
    let crowded = Condition { parked_cars: 1.0, seed: 11, ..Condition::reference() };
    let mut changed_nodes = 0;
    for p in &poses {
        let (plain, parked) = (r.render(p, &Condition::reference()), r.render(p, &crowded));
        // The road 2.4 to 3.8 m ahead, within 0.4 m either side of the line of sight.
        let (w, h) = (plain.width(), plain.height());
        for y in h * 4 / 5..h {
            for x in w / 2 - 20..w / 2 + 20 {
                assert_eq!(plain.get_pixel(x, y), parked.get_pixel(x, y), "pixel ({x}, {y})");
            }
        }
        changed_nodes += usize::from(plain != parked);
    }
    assert_eq!(changed_nodes, poses.len(), "every view shows some parked car");
}
