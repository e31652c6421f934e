//! The fast renderer draws the reference renderer's bytes: every node of Town 02, of a
//! generated town and of a Town 01-sized generated town, under the reference condition and
//! under drawn conditions of every family, on both the AVX2 and the baseline SSE2 path.

use image::GrayImage;

use super::super::{Condition, Family, RenderSettings};
use super::FastRenderer;
use crate::map::{CameraPose, Map};

fn load(spec: &str, settings: &RenderSettings) -> (FastRenderer, Vec<CameraPose>) {
    let map = Map::load(spec).expect("map loads");
    let poses = map.nodes.iter().filter_map(|n| n.pose).collect();
    (FastRenderer::new(map.geometry.as_ref().expect("geometry"), settings), poses)
}

/// Panics with where two pictures first differ, if they do.
fn same(want: &GrayImage, got: &GrayImage, what: &str) {
    if want == got {
        return;
    }
    let w = want.width() as usize;
    let diff: Vec<(usize, u8, u8)> =
        want.as_raw().iter().zip(got.as_raw()).enumerate().filter(|(_, (a, b))| a != b).map(|(j, (a, b))| (j, *a, *b)).collect();
    let (j, a, b) = diff[0];
    panic!("{what}: {} pixels differ, first at ({}, {}): reference {a}, fast {b}", diff.len(), j % w, j / w);
}

/// Compares the reference and the fast renderer on every pose, under `conditions(pose index)`
/// (each pose under each condition of its list); `baseline` also checks the SSE2 path. Returns
/// the number of views compared.
fn compare(r: &FastRenderer, poses: &[CameraPose], baseline: bool, conditions: impl Fn(usize) -> Vec<Condition>) -> usize {
    let mut n = 0;
    for (i, p) in poses.iter().enumerate() {
        for c in conditions(i) {
            let what = format!("pose {i} ({p:?}) under {c:?}");
            let want = r.reference().render(p, &c);
            same(&want, &r.render(p, &c), &what);
            if baseline {
                same(&want, &r.render_baseline(p, &c), &format!("{what}, SSE2 path"));
            }
            n += 1;
        }
    }
    n
}

/// `k` conditions of `family` for pose `i`, from seeds no other pose uses.
fn drawn(family: Family, i: usize, k: usize) -> impl Iterator<Item = Condition> {
    (0..k).map(move |j| Condition::draw(((i * 31 + j) as u64) << 3 | family as u64, &[family]))
}

#[test]
fn town02_every_node_under_the_reference_and_every_family() {
    let (r, poses) = load("builtin:town02", &RenderSettings::default());
    assert_eq!(poses.len(), 32);
    let reference = compare(&r, &poses, true, |_| vec![Condition::reference()]);
    let mut per_family = Vec::new();
    for f in Family::ALL {
        // Four conditions per node and family, the first on both paths.
        let n = compare(&r, &poses, true, |i| drawn(f, i, 1).collect())
            + compare(&r, &poses, false, |i| drawn(f, i, 4).skip(1).collect());
        per_family.push((f.name(), n));
    }
    println!("town02: {reference} reference views, drawn {per_family:?}, all identical");
}

#[test]
fn town02_other_settings_and_the_unseen_seeds() {
    // A lens whose width is not a multiple of the lane count, another town seed and camera.
    let s = RenderSettings { width: 320, height: 120, fov_deg: 90.0, camera_height_m: 2.0, seed: 7 };
    let (r, poses) = load("builtin:town02", &s);
    let n = compare(&r, &poses, true, |i| {
        let mut c = vec![Condition::reference()];
        c.extend(Family::ALL.iter().map(|&f| Condition::draw((1 << 32) + i as u64 * 5 + f as u64, &[f])));
        c
    });
    println!("town02 320x120: {n} views identical");
}

#[test]
fn a_generated_town_every_node_under_the_reference_and_every_family() {
    let (r, poses) = load("generate:4x4:seed=3", &RenderSettings::default());
    let n = compare(&r, &poses, false, |i| {
        let mut c = vec![Condition::reference()];
        c.extend(Family::ALL.iter().flat_map(|&f| drawn(f, i, 1)));
        c
    });
    println!("generate:4x4:seed=3: {} nodes, {n} views identical", poses.len());
}

#[test]
fn a_town01_sized_generated_town_every_node() {
    // 8 x 7 blocks of 48 m, about Town 01's extent, with 102 road segments.
    let (r, poses) = load("generate:8x7:seed=1", &RenderSettings::default());
    let n = compare(&r, &poses, false, |i| {
        let f = Family::ALL[i % Family::ALL.len()];
        std::iter::once(Condition::reference()).chain(drawn(f, i, 1)).collect()
    });
    println!("generate:8x7:seed=1: {} nodes, {n} views identical", poses.len());
}

#[test]
fn render_into_fills_a_caller_buffer_and_repeats_itself() {
    let (r, poses) = load("builtin:town02", &RenderSettings::default());
    let (w, h) = r.size();
    let mut buf = vec![7u8; (w * h) as usize];
    let c = Condition::draw(5, &[Family::Rain]);
    r.render_into(&poses[3], &c, &mut buf);
    assert_eq!(buf, r.reference().render(&poses[3], &c).into_raw());
    // A view in between leaves no trace in the next one.
    let _ = r.render(&poses[9], &Condition::draw(6, &[Family::Dusk]));
    let mut again = vec![0u8; buf.len()];
    r.render_into(&poses[3], &c, &mut again);
    assert_eq!(buf, again);
}

#[test]
fn the_interpolated_ground_keeps_the_reference_condition_and_stays_close_under_drawn_ones() {
    use super::GroundShading;
    let map = Map::load("builtin:town02").expect("map loads");
    let geometry = map.geometry.as_ref().expect("geometry");
    let poses: Vec<CameraPose> = map.nodes.iter().filter_map(|n| n.pose).collect();
    let r = FastRenderer::new(geometry, &RenderSettings::default()).with_ground(GroundShading::Interpolated);
    assert_eq!(r.ground(), GroundShading::Interpolated);
    // The fixed world's pictures never change.
    for (i, p) in poses.iter().enumerate().step_by(3) {
        same(&r.reference().render(p, &Condition::reference()), &r.render(p, &Condition::reference()), &format!("pose {i}"));
    }
    let (mut abs, mut over_8, mut pixels, mut differing) = (0u64, 0u64, 0u64, 0usize);
    for (i, p) in poses.iter().enumerate() {
        let c = Condition::draw(0x5EED_0000 + i as u64, &[Family::ALL[i % Family::ALL.len()]]);
        let got = r.render(p, &c);
        // Deterministic, and the same on the baseline path (the same lane-wise operations).
        assert_eq!(got, r.render(p, &c), "pose {i} twice");
        assert_eq!(got, r.render_baseline(p, &c), "pose {i} on the SSE2 path");
        let want = r.reference().render(p, &c);
        differing += usize::from(got != want);
        for (&a, &b) in want.as_raw().iter().zip(got.as_raw()) {
            let d = a.abs_diff(b);
            abs += u64::from(d);
            over_8 += u64::from(d > 8);
        }
        pixels += want.as_raw().len() as u64;
    }
    let (mean, share) = (abs as f64 / pixels as f64, over_8 as f64 / pixels as f64);
    println!("interpolated ground over {} drawn views: mean |d| {mean:.4}, > 8: {:.4}%", poses.len(), 100.0 * share);
    // Other bytes (it does interpolate), within the bound the issue of other bytes allows
    // (1 grey level on average; bench render measures about 0.1 to 0.2) and with few pixels far off.
    assert!(differing > poses.len() / 2, "only {differing} of {} views differ: is the ground interpolated?", poses.len());
    assert!(mean < 0.5, "mean absolute difference {mean} grey levels");
    assert!(share < 0.01, "{share} of the pixels off by more than 8");
}

#[test]
fn the_lane_wise_exponential_is_within_a_few_ulp_of_libm() {
    let mut worst = 0.0f32;
    for i in 0..=200_000 {
        let x = -87.0 + 87.0 * i as f32 / 200_000.0;
        let (want, got) = (x.exp(), super::lanes::exp_approx(x));
        worst = worst.max(((got - want) / want).abs());
    }
    assert!(worst < 4.0 * f32::EPSILON, "relative error {worst}");
    assert_eq!(super::lanes::exp_approx(0.0), 1.0);
    assert!(super::lanes::exp_approx(-1000.0) > 0.0 && super::lanes::exp_approx(-1000.0) < 1e-37);
}

#[test]
fn a_halved_lens_looks_through_the_middle_of_each_2x2_block() {
    use super::super::view::Lens;
    for width in [691u32, 690, 320] {
        let full = Lens::new(&RenderSettings { width, ..RenderSettings::default() });
        let half = full.halved();
        assert_eq!((half.width, half.height), (width / 2, full.height / 2));
        for x in 0..half.width {
            // Half-resolution pixel x's centre is the corner shared by full pixels 2x and 2x+1.
            let (u_half, u_full) = ((x as f32 + 0.5 - half.centre_x) / half.focal, ((2 * x + 1) as f32 - full.centre_x) / full.focal);
            assert!((u_half - u_full).abs() <= 1e-6 * u_full.abs().max(1.0), "width {width}, column {x}: {u_half} against {u_full}");
        }
        for y in 0..half.height {
            let (t_half, t_full) = ((y as f32 + 0.5 - half.horizon) / half.focal, ((2 * y + 1) as f32 - full.horizon) / full.focal);
            assert!((t_half - t_full).abs() <= 1e-6 * t_full.abs().max(1.0), "row {y}: {t_half} against {t_full}");
        }
    }
}

#[test]
fn half_resolution_keeps_the_reference_condition_and_stays_close_pooled() {
    use super::{GroundShading, Resolution};
    use crate::pooled::{pool, InputShape};
    let map = Map::load("builtin:town02").expect("map loads");
    let geometry = map.geometry.as_ref().expect("geometry");
    let poses: Vec<CameraPose> = map.nodes.iter().filter_map(|n| n.pose).collect();
    let r = FastRenderer::new(geometry, &RenderSettings::default()).with_ground(GroundShading::Interpolated).with_resolution(Resolution::Half);
    assert_eq!(r.resolution(), Resolution::Half);
    for (i, p) in poses.iter().enumerate().step_by(4) {
        same(&r.reference().render(p, &Condition::reference()), &r.render(p, &Condition::reference()), &format!("pose {i}"));
    }
    let (w, h) = r.size();
    let shape = InputShape::new(h, w, 4);
    let (mut want_pooled, mut got_pooled) = (vec![0u8; shape.input_len()], vec![0u8; shape.input_len()]);
    let (mut abs, mut pooled_abs, mut pixels, mut pooled_pixels) = (0u64, 0u64, 0u64, 0u64);
    let mut noisy_blocks = 0usize;
    for (i, p) in poses.iter().enumerate() {
        let c = Condition::draw(0x4A1F_0000 + i as u64, &[Family::ALL[i % Family::ALL.len()]]);
        let got = r.render(p, &c);
        assert_eq!(got.dimensions(), (w, h));
        assert_eq!(got, r.render(p, &c), "pose {i} twice");
        assert_eq!(got, r.render_baseline(p, &c), "pose {i} on the SSE2 path");
        // The sensor's noise is per pixel: a 2 x 2 block shaded as one value is not one byte.
        noisy_blocks += got.as_raw().chunks_exact(w as usize).step_by(2).map(|row| row.chunks_exact(2).filter(|b| b[0] != b[1]).count()).sum::<usize>();
        let want = r.reference().render(p, &c);
        abs += want.as_raw().iter().zip(got.as_raw()).map(|(&a, &b)| u64::from(a.abs_diff(b))).sum::<u64>();
        pixels += want.as_raw().len() as u64;
        pool(shape, want.as_raw(), &mut want_pooled);
        pool(shape, got.as_raw(), &mut got_pooled);
        pooled_abs += want_pooled.iter().zip(&got_pooled).map(|(&a, &b)| u64::from(a.abs_diff(b))).sum::<u64>();
        pooled_pixels += want_pooled.len() as u64;
    }
    let (mean, pooled_mean) = (abs as f64 / pixels as f64, pooled_abs as f64 / pooled_pixels as f64);
    println!("half resolution over {} drawn views: mean |d| {mean:.4} in the pictures, {pooled_mean:.4} pooled 4x4", poses.len());
    assert!(noisy_blocks > poses.len() * 1000, "only {noisy_blocks} pairs of neighbours differ: is the noise per pixel?");
    // Shading a quarter of the pixels moves edges by up to a pixel: the pictures differ (bench
    // render measures 1.4-2.4 grey levels), what the network sees pooled much less.
    assert!(mean > 0.5, "mean absolute difference {mean}: is the view shaded at half resolution?");
    assert!(pooled_mean < 1.0, "pooled mean absolute difference {pooled_mean} grey levels");
}

#[test]
fn the_pooled_view_is_the_pooled_picture_at_every_factor_and_resolution() {
    use super::{GroundShading, Resolution};
    use crate::pooled::{pool, InputShape};
    // 691 and 250 leave a partial block at factors 2, 3 and 4; the map's own size does not at 2.
    for (settings, spec) in [(RenderSettings::default(), "builtin:town02"), (RenderSettings { width: 250, height: 97, ..RenderSettings::default() }, "generate:8x7:seed=1")] {
        let map = Map::load(spec).expect("map loads");
        let geometry = map.geometry.as_ref().expect("geometry");
        let poses: Vec<CameraPose> = map.nodes.iter().filter_map(|n| n.pose).collect();
        for resolution in [Resolution::Full, Resolution::Half] {
            let r = FastRenderer::new(geometry, &settings).with_ground(GroundShading::Interpolated).with_resolution(resolution);
            let (w, h) = r.size();
            for (i, p) in poses.iter().enumerate().step_by(5) {
                let conditions = [Condition::reference(), Condition::draw(0x9001 + i as u64, &[Family::ALL[i % Family::ALL.len()]])];
                for (c, k) in conditions.iter().flat_map(|c| [1, 2, 3, 4].map(|k| (c, k))) {
                    let shape = InputShape::new(h, w, k);
                    let mut want = vec![0u8; shape.input_len()];
                    pool(shape, r.render(p, c).as_raw(), &mut want);
                    // Filled with a value no block has, so a byte left unwritten shows.
                    let mut got = vec![0xA5u8; shape.input_len()];
                    r.render_pooled(p, c, k, &mut got);
                    let what = format!("{spec} pose {i} under {c:?} at {resolution:?}, pooled by {k}");
                    assert_eq!(want, got, "{what}");
                    got.fill(0x5A);
                    r.render_pooled_baseline(p, c, k, &mut got);
                    assert_eq!(want, got, "{what}, SSE2 path");
                }
            }
        }
    }
}
