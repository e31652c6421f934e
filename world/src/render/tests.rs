//! Properties of the front views on a small grid map and on the Town 02 layout.

use image::GrayImage;

use super::{render_views, RenderSettings};
use crate::map::geometry::{CameraPose, RoadGeometry, RoadSegment, Vec2};

type Edge = ((f32, f32), (f32, f32));

fn geometry(edges: &[Edge], unit: f32) -> RoadGeometry {
    let p = |(x, y): (f32, f32)| Vec2::new(x * unit, y * unit);
    RoadGeometry {
        segments: edges.iter().map(|&(a, b)| RoadSegment { a: p(a), b: p(b) }).collect(),
        lane_width: 3.5,
        sidewalk_width: 2.5,
    }
}

/// One pose per directed segment: on the right lane, 6 m before the junction box.
fn poses(geom: &RoadGeometry) -> Vec<CameraPose> {
    let lw = geom.lane_width;
    geom.segments
        .iter()
        .flat_map(|s| [(s.a, s.b), (s.b, s.a)])
        .map(|(u, v)| {
            let dir = v.sub(u).normalized();
            let right = Vec2::new(-dir.y, dir.x);
            CameraPose { position: v.sub(dir.scale(lw + 6.0)).add(right.scale(0.5 * lw)), heading: dir.y.atan2(dir.x) }
        })
        .collect()
}

/// A 3x3 grid of junctions 50 m apart with two roads missing: T-junctions, corners, a
/// straight-through junction and a dead end.
fn grid_map() -> RoadGeometry {
    let mut edges = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            let (x, y) = (i as f32, j as f32);
            if i < 2 && (i, j) != (1, 1) {
                edges.push(((x, y), (x + 1.0, y)));
            }
            if j < 2 && (i, j) != (0, 1) {
                edges.push(((x, y), (x, y + 1.0)));
            }
        }
    }
    geometry(&edges, 50.0)
}

const TOWN02: [Edge; 16] = [
    ((0.0, 10.0), (0.0, 24.0)),
    ((24.0, 24.0), (6.0, 24.0)),
    ((24.0, 0.0), (24.0, 10.0)),
    ((0.0, 0.0), (24.0, 0.0)),
    ((0.0, 10.0), (0.0, 0.0)),
    ((24.0, 10.0), (24.0, 16.0)),
    ((0.0, 10.0), (6.0, 10.0)),
    ((6.0, 24.0), (0.0, 24.0)),
    ((6.0, 10.0), (17.0, 10.0)),
    ((6.0, 24.0), (6.0, 16.0)),
    ((24.0, 16.0), (24.0, 24.0)),
    ((6.0, 16.0), (6.0, 10.0)),
    ((24.0, 16.0), (17.0, 16.0)),
    ((17.0, 16.0), (6.0, 16.0)),
    ((17.0, 10.0), (24.0, 10.0)),
    ((17.0, 16.0), (17.0, 10.0)),
];

fn pool4(img: &GrayImage) -> Vec<f32> {
    let (w, h) = (img.width() / 4, img.height() / 4);
    let mut out = Vec::with_capacity((w * h) as usize);
    for by in 0..h {
        for bx in 0..w {
            let sum: u32 = (0..16).map(|i| img.get_pixel(bx * 4 + i % 4, by * 4 + i / 4)[0] as u32).sum();
            out.push(sum as f32 / 16.0);
        }
    }
    out
}

fn mean_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32
}

/// Smallest pairwise mean absolute difference, at full resolution and after 4x4 pooling.
fn min_pairwise_difference(views: &[GrayImage]) -> (f32, f32) {
    let full: Vec<Vec<f32>> = views.iter().map(|v| v.as_raw().iter().map(|&p| p as f32).collect()).collect();
    let pooled: Vec<Vec<f32>> = views.iter().map(pool4).collect();
    let (mut min_full, mut min_pooled) = (f32::INFINITY, f32::INFINITY);
    for i in 0..views.len() {
        for j in i + 1..views.len() {
            min_full = min_full.min(mean_abs_diff(&full[i], &full[j]));
            min_pooled = min_pooled.min(mean_abs_diff(&pooled[i], &pooled[j]));
        }
    }
    (min_full, min_pooled)
}

fn region_mean(img: &GrayImage, x: (f32, f32), y: (f32, f32)) -> f32 {
    let (w, h) = (img.width() as f32, img.height() as f32);
    let (x0, x1, y0, y1) = ((x.0 * w) as u32, (x.1 * w) as u32, (y.0 * h) as u32, (y.1 * h) as u32);
    let mut sum = 0.0;
    for yy in y0..y1 {
        for xx in x0..x1 {
            sum += img.get_pixel(xx, yy)[0] as f32;
        }
    }
    sum / ((x1 - x0) * (y1 - y0)) as f32
}

#[test]
fn same_seed_same_bytes_other_seed_other_images() {
    let geom = grid_map();
    let poses = poses(&geom);
    let s = RenderSettings { seed: 11, ..RenderSettings::default() };
    let a = render_views(&geom, &poses, &s);
    assert_eq!(a, render_views(&geom, &poses, &s));
    let b = render_views(&geom, &poses, &RenderSettings { seed: 12, ..s });
    for (x, y) in a.iter().zip(&b) {
        assert_ne!(x, y);
    }
}

#[test]
fn grid_views_are_clearly_distinct() {
    let geom = grid_map();
    let views = render_views(&geom, &poses(&geom), &RenderSettings::default());
    let (full, pooled) = min_pairwise_difference(&views);
    println!("grid map: min pairwise mean abs diff {full:.2} full, {pooled:.2} pooled 4x4");
    assert!(pooled > 2.0 && full > 2.0, "{full} {pooled}");
}

#[test]
fn town02_views_are_clearly_distinct() {
    let geom = geometry(&TOWN02, 8.0);
    let poses = poses(&geom);
    assert_eq!(poses.len(), 32);
    let views = render_views(&geom, &poses, &RenderSettings::default());
    let (full, pooled) = min_pairwise_difference(&views);
    println!("town 02: min pairwise mean abs diff {full:.2} full, {pooled:.2} pooled 4x4");
    assert!(pooled > 2.0 && full > 2.0, "{full} {pooled}");
}

#[test]
fn views_have_the_requested_size_and_a_road_ahead() {
    let geom = grid_map();
    let s = RenderSettings { width: 320, height: 120, ..RenderSettings::default() };
    for (i, img) in render_views(&geom, &poses(&geom), &s).iter().enumerate() {
        assert_eq!((img.width(), img.height()), (320, 120));
        let (lo, hi) = img.pixels().fold((255, 0), |(lo, hi), p| (lo.min(p[0]), hi.max(p[0])));
        assert!(hi - lo > 100, "view {i} has contrast {lo}..{hi}");
        let road = region_mean(img, (0.42, 0.58), (0.85, 1.0));
        let kerb_side = region_mean(img, (0.9, 1.0), (0.85, 1.0));
        let whole = region_mean(img, (0.0, 1.0), (0.0, 1.0));
        assert!(
            road + 20.0 < kerb_side && road + 20.0 < whole,
            "view {i}: road {road}, side {kerb_side}, mean {whole}"
        );
    }
}

#[test]
fn degenerate_input_gives_valid_images() {
    let s = RenderSettings::default();
    let pose = CameraPose { position: Vec2::new(0.0, 0.0), heading: 0.0 };
    assert!(render_views(&grid_map(), &[], &s).is_empty());

    let empty = RoadGeometry { segments: vec![], lane_width: 3.5, sidewalk_width: 2.5 };
    let sky_and_ground = &render_views(&empty, &[pose], &s)[0];
    assert_eq!((sky_and_ground.width(), sky_and_ground.height()), (691, 256));
    assert!(sky_and_ground.pixels().any(|p| p[0] != sky_and_ground.get_pixel(0, 0)[0]));

    let point = Vec2::new(5.0, 5.0);
    let segments = vec![
        RoadSegment { a: point, b: point },
        RoadSegment { a: Vec2::new(0.0, 0.0), b: Vec2::new(1e7, 0.0) },
        RoadSegment { a: Vec2::new(0.0, f32::NAN), b: Vec2::new(1e30, -1e30) },
        RoadSegment { a: Vec2::new(-1e30, 3.0), b: Vec2::new(1e30, -1e30) },
    ];
    let odd = RoadGeometry { segments, lane_width: f32::NAN, sidewalk_width: -1.0 };
    let nan_pose = CameraPose { position: Vec2::new(f32::NAN, 1.0), heading: f32::INFINITY };
    for (w, h) in [(0, 0), (1, 1), (7, 3)] {
        let tiny = RenderSettings { width: w, height: h, fov_deg: 0.0, camera_height_m: -1.0, seed: 0 };
        for img in render_views(&odd, &[pose, nan_pose], &tiny) {
            assert_eq!((img.width(), img.height()), (w, h));
        }
    }
}

#[test]
fn the_ground_distance_of_a_row_is_where_the_renderer_draws_the_road() {
    let s = RenderSettings::default();
    let lens = super::view::Lens::new(&s);
    for depth in [2.5f32, 10.0, 40.0, 160.0] {
        let row = lens.row_of(0.0, depth);
        let back = s.ground_distance_m(row).expect("the road lies below the horizon");
        assert!((back - depth).abs() < 1e-3 * depth, "{depth} m -> row {row} -> {back} m");
    }
    // The bottom row of the default 256-row view sees the road about 2.4 m ahead (1.6 m camera,
    // 120 degree lens: focal 199.5 px, horizon at row 120.3).
    let near = s.ground_distance_m(255.5).unwrap();
    assert!((near - 1.6 * 199.47 / (255.5 - 120.32)).abs() < 0.01, "{near}");
    assert_eq!(s.ground_distance_m(120.0), None, "above the horizon");
    assert_eq!(s.ground_distance_m(0.5), None);
}
