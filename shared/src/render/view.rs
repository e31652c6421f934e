//! Front-view camera images: a pinhole camera over a flat ground plane with 2.5-D buildings.
//!
//! Each image column casts one ray in the ground plane. The nearest building wall it enters
//! covers the rows between its roofline and its foot; taller walls further along the ray show
//! above it, so walls are visited nearest first and each only fills rows still open above the
//! previous roofline. Below the nearest wall's foot every row is ground, shaded by intersecting
//! the pixel's ray with the ground. Trees are round sprites drawn last against a per-row depth.

use image::GrayImage;

use super::ground;
use super::roads::Roads;
use super::scene::{Building, Scene, Tree};
use super::shading::{self, Wall, TRUNK};
use super::condition::Condition;
use super::RenderSettings;
use crate::map::geometry::{CameraPose, RoadGeometry, Vec2};

/// Walls closer than this along the view axis are ignored (the camera is inside them).
const NEAR_CLIP_M: f32 = 0.1;
/// Ground beyond this is plain fog.
const FAR_GROUND_M: f32 = 3000.0;
const TRUNK_RADIUS_M: f32 = 0.18;
/// Horizon row as a fraction of the image height (slightly above the middle).
const HORIZON: f32 = 0.47;

/// Renders the front view of each pose under the reference condition. Same inputs =>
/// byte-identical images.
pub fn render_views(geom: &RoadGeometry, poses: &[CameraPose], s: &RenderSettings) -> Vec<GrayImage> {
    if poses.is_empty() {
        return Vec::new();
    }
    let r = Renderer::new(geom, s);
    let reference = Condition::reference();
    poses.iter().map(|p| r.render(p, &reference)).collect()
}

/// A map's town built once (roads, buildings, trees, the lens), for rendering many views of it
/// under any [`Condition`]: the `per_visit` world renders one at every step.
pub struct Renderer {
    roads: Roads,
    scene: Scene,
    lens: Lens,
    seed: u32,
}

impl Renderer {
    pub fn new(geom: &RoadGeometry, s: &RenderSettings) -> Renderer {
        let roads = Roads::new(geom);
        let scene = Scene::build(&roads, s.seed);
        Renderer { roads, scene, lens: Lens::new(s), seed: (s.seed ^ (s.seed >> 32)) as u32 }
    }

    /// The view from `pose` (a node's pose) under `condition`. Same inputs => same bytes.
    pub fn render(&self, pose: &CameraPose, condition: &Condition) -> GrayImage {
        let camera = condition.camera(pose);
        View::new(&self.roads, &self.scene, &self.lens, &camera, self.seed).render()
    }
}

/// Image geometry shared by all views of one call.
struct Lens {
    width: u32,
    height: u32,
    /// Focal length in pixels (square pixels, so it serves both axes).
    focal: f32,
    horizon: f32,
    camera_height: f32,
}

impl Lens {
    fn new(s: &RenderSettings) -> Lens {
        let fov = if s.fov_deg.is_finite() { s.fov_deg.clamp(1.0, 179.0) } else { 120.0 };
        let camera_height = if s.camera_height_m.is_finite() { s.camera_height_m.max(0.1) } else { 1.6 };
        Lens {
            width: s.width,
            height: s.height,
            focal: (0.5 * s.width.max(1) as f32) / (0.5 * fov.to_radians()).tan(),
            horizon: HORIZON * s.height as f32,
            camera_height,
        }
    }

    /// Image rows whose centres lie in `[from, to)`.
    fn rows(&self, from: f32, to: f32) -> std::ops::Range<usize> {
        let clamp = |y: f32| (y - 0.5).ceil().clamp(0.0, self.height as f32) as usize;
        clamp(from)..clamp(to)
    }

    /// Image row of a point `z` metres high at forward depth `depth`.
    fn row_of(&self, z: f32, depth: f32) -> f32 {
        self.horizon + (self.camera_height - z) * self.focal / depth
    }

    /// Height in metres seen at image row centre `yc` on something at forward depth `depth`.
    fn z_at(&self, yc: f32, depth: f32) -> f32 {
        self.camera_height - (yc - self.horizon) * depth / self.focal
    }
}

/// Where a column's ray enters a building.
struct Hit<'a> {
    /// Forward depth of the entry point (the ray is `pos + depth * d`, `d` has unit forward part).
    depth: f32,
    wall: Wall<'a>,
    tangent: Vec2,
    u: f32,
}

struct View<'a> {
    roads: &'a Roads,
    lens: &'a Lens,
    pos: Vec2,
    fwd: Vec2,
    right: Vec2,
    buildings: Vec<&'a Building>,
    trees: Vec<&'a Tree>,
    seed: u32,
}

impl<'a> View<'a> {
    fn new(roads: &'a Roads, scene: &'a Scene, lens: &'a Lens, pose: &CameraPose, seed: u32) -> View<'a> {
        let fwd = Vec2::from_heading(pose.heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        let pos = pose.position;
        // Inward normals of the two side planes of the view frustum: a bounding circle that lies
        // outside either cannot be hit by any column's ray.
        let half_fov = (0.5 * lens.width as f32 / lens.focal).atan();
        let (sin, cos) = half_fov.sin_cos();
        let sides = [fwd.scale(sin).add(right.scale(cos)), fwd.scale(sin).sub(right.scale(cos))];
        let visible = |c: Vec2, r: f32| sides.iter().all(|n| c.sub(pos).dot(*n) > -r);
        View {
            roads,
            lens,
            pos,
            fwd,
            right,
            buildings: scene.buildings.iter().filter(|b| visible(b.centre, b.half.length())).collect(),
            trees: scene.trees.iter().filter(|t| visible(t.pos, t.radius)).collect(),
            seed,
        }
    }

    fn render(&self) -> GrayImage {
        let lens = self.lens;
        let (cols, rows) = (lens.width as usize, lens.height as usize);
        let mut img = GrayImage::new(lens.width, lens.height);
        let pixels: &mut [u8] = &mut img;
        let (mut value, mut depth) = (vec![0.0f32; rows], vec![f32::INFINITY; rows]);
        let mut hits = Vec::new();
        for x in 0..lens.width {
            let d = self.fwd.add(self.right.scale((x as f32 + 0.5 - 0.5 * lens.width as f32) / lens.focal));
            self.column(d, &mut hits, &mut value, &mut depth);
            for (px, v) in pixels[x as usize..].iter_mut().step_by(cols).zip(&value) {
                *px = (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
        img
    }

    /// Fills one column's brightness and forward depth per row, for the ray direction `d`.
    fn column<'h>(&'h self, d: Vec2, hits: &mut Vec<Hit<'h>>, value: &mut [f32], depth: &mut [f32]) {
        let lens = self.lens;
        let k = d.length();
        hits.clear();
        hits.extend(self.buildings.iter().filter_map(|b| enter(b, self.pos, d)));
        hits.sort_unstable_by(|a, b| a.depth.total_cmp(&b.depth));

        let mut open_above = f32::INFINITY;
        let mut ground_from = lens.horizon;
        for (i, hit) in hits.iter().enumerate() {
            let top = lens.row_of(hit.wall.building.height, hit.depth);
            let bottom = lens.row_of(0.0, hit.depth);
            if i == 0 {
                ground_from = bottom;
                open_above = bottom;
            }
            if top < open_above {
                self.wall_rows(hit, d, k, lens.rows(top, open_above.min(bottom)), value, depth);
                open_above = top;
            }
            if open_above <= 0.0 {
                break;
            }
        }
        for y in lens.rows(f32::NEG_INFINITY, open_above.min(lens.horizon)) {
            let tan_elev = (lens.horizon - (y as f32 + 0.5)) / lens.focal;
            value[y] = shading::sky(tan_elev, |dist| self.pos.add(d.scale(dist)), self.seed);
            depth[y] = f32::INFINITY;
        }
        for y in lens.rows(ground_from.max(lens.horizon), f32::INFINITY) {
            let (v, t) = self.ground(d, y as f32 + 0.5);
            value[y] = shading::fog(v, t * k);
            depth[y] = t;
        }
        for tree in &self.trees {
            self.tree(tree, d, k, value, depth);
        }
    }

    fn wall_rows(
        &self,
        hit: &Hit,
        d: Vec2,
        k: f32,
        rows: std::ops::Range<usize>,
        value: &mut [f32],
        depth: &mut [f32],
    ) {
        let lens = self.lens;
        let n = hit.wall.normal;
        // How far the wall coordinate moves between neighbouring columns (from differentiating
        // the ray/wall intersection), so window textures can be filtered over one pixel.
        let du = (hit.depth
            * (hit.tangent.dot(self.right) - hit.tangent.dot(d) * n.dot(self.right) / n.dot(d).min(-1e-6)))
        .abs()
            / lens.focal;
        let strip = hit.wall.strip(hit.u, du, hit.depth / lens.focal);
        let fog = shading::Fog::at(hit.depth * k);
        for y in rows {
            value[y] = fog.apply(strip.shade(lens.z_at(y as f32 + 0.5, hit.depth)));
            depth[y] = hit.depth;
        }
    }

    /// Ground brightness and forward depth seen at row centre `yc`.
    fn ground(&self, d: Vec2, yc: f32) -> (f32, f32) {
        let lens = self.lens;
        let below = yc - lens.horizon;
        let t = lens.camera_height * lens.focal / below;
        if !(below > 0.0 && t < FAR_GROUND_M) {
            return (shading::FOG, FAR_GROUND_M);
        }
        let g = self.pos.add(d.scale(t));
        let eu = self.right.scale(t / lens.focal);
        let ev = d.scale(t * t / (lens.camera_height * lens.focal));
        (ground::shade(self.roads, g, eu, ev, self.seed), t)
    }

    fn tree(&self, tree: &Tree, d: Vec2, k: f32, value: &mut [f32], depth: &mut [f32]) {
        let lens = self.lens;
        let rel = tree.pos.sub(self.pos);
        let along = rel.dot(d) / k;
        let e = d.cross(rel) / k;
        if along < 0.3 || e.abs() >= tree.radius {
            return;
        }
        let t = along / k;
        let half = (tree.radius * tree.radius - e * e).sqrt();
        let footprint = t / lens.focal;
        let crown = lens.rows(lens.row_of(tree.crown_z + half, t), lens.row_of(tree.crown_z - half, t));
        let trunk = if e.abs() < TRUNK_RADIUS_M {
            lens.rows(lens.row_of(tree.crown_z - 0.5 * tree.radius, t), lens.row_of(0.0, t))
        } else {
            0..0
        };
        for y in crown.chain(trunk) {
            if depth[y] > t {
                let z = lens.z_at(y as f32 + 0.5, t);
                let c = if z < tree.crown_z - half { TRUNK } else { shading::crown(tree, e, z, footprint) };
                value[y] = shading::fog(c, along);
                depth[y] = t;
            }
        }
    }
}

/// Slab test of the ray `p + t * d` against a building's footprint: where it enters, if ahead.
fn enter<'a>(b: &'a Building, p: Vec2, d: Vec2) -> Option<Hit<'a>> {
    let (ax, ay) = (b.axis, b.normal());
    let o = p.sub(b.centre);
    let (ox, oy, dx, dy) = (o.dot(ax), o.dot(ay), d.dot(ax), d.dot(ay));
    let slab = |o: f32, d: f32, h: f32| {
        if d.abs() < 1e-9 {
            (o.abs() <= h).then_some((f32::NEG_INFINITY, f32::INFINITY))
        } else {
            let (t1, t2) = ((-h - o) / d, (h - o) / d);
            Some((t1.min(t2), t1.max(t2)))
        }
    };
    let (x_in, x_out) = slab(ox, dx, b.half.x)?;
    let (y_in, y_out) = slab(oy, dy, b.half.y)?;
    let t = x_in.max(y_in);
    if t > x_out.min(y_out) || t <= NEAR_CLIP_M {
        return None;
    }
    let (normal, tangent, u, length) = if x_in > y_in {
        (ax.scale(-dx.signum()), ay, oy + t * dy + b.half.y, 2.0 * b.half.y)
    } else {
        (ay.scale(-dy.signum()), ax, ox + t * dx + b.half.x, 2.0 * b.half.x)
    };
    Some(Hit { depth: t, wall: Wall { building: b, normal, length }, tangent, u })
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer").field("buildings", &self.scene.buildings.len()).field("trees", &self.scene.trees.len()).finish()
    }
}
