//! The fast renderer draws the reference renderer's bytes: every node of Town 02, of a
//! generated town and of a Town 01-sized generated town, under the reference condition and
//! under drawn conditions of every family.

use super::super::{Condition, Family, RenderSettings};
use super::FastRenderer;
use crate::map::{CameraPose, Map};

fn load(spec: &str) -> (FastRenderer, Vec<CameraPose>) {
    let map = Map::load(spec).expect("map loads");
    let poses = map.nodes.iter().filter_map(|n| n.pose).collect();
    (FastRenderer::new(map.geometry.as_ref().expect("geometry"), &RenderSettings::default()), poses)
}

/// Compares both renderers on `poses` under `condition(i)` for pose `i`; panics on the first
/// difference with where it is. Returns the number of views compared.
fn compare(r: &FastRenderer, poses: &[CameraPose], what: &str, condition: impl Fn(usize) -> Condition) -> usize {
    for (i, p) in poses.iter().enumerate() {
        let c = condition(i);
        let (want, got) = (r.reference().render(p, &c), r.render(p, &c));
        if want != got {
            let (w, _) = r.size();
            let (n, first) = want
                .as_raw()
                .iter()
                .zip(got.as_raw())
                .enumerate()
                .filter(|(_, (a, b))| a != b)
                .fold((0, None), |(n, f), (j, (a, b))| (n + 1, f.or(Some((j % w as usize, j / w as usize, *a, *b)))));
            panic!("{what}: pose {i} condition {c:?}: {n} pixels differ, first (x, y, want, got) {first:?}");
        }
    }
    poses.len()
}

#[test]
fn town02_reference_and_every_family() {
    let (r, poses) = load("builtin:town02");
    let mut n = compare(&r, &poses, "town02 reference", |_| Condition::reference());
    for f in Family::ALL {
        n += compare(&r, &poses, f.name(), |i| Condition::draw(1000 + i as u64, &[f]));
    }
    println!("town02: {n} views identical");
}
