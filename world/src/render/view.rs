//! Front-view camera images: a pinhole camera over a flat ground plane with 2.5-D buildings.
//!
//! Each image column casts one ray in the ground plane. The nearest building wall it enters
//! covers the rows between its roofline and its foot; taller walls further along the ray show
//! above it, so walls are visited nearest first and each only fills rows still open above the
//! previous roofline. Below the nearest wall's foot every row is ground, shaded by intersecting
//! the pixel's ray with the ground, darkened where the column's shadow spans cover it and, when
//! wet, mirroring the rows above the horizon. Parked cars and trees are drawn last against a
//! per-row depth, and the sensor turns brightness into bytes.

use std::sync::Arc;

use image::GrayImage;

use super::cars::{Car, Slots};
use super::condition::Condition;
use super::ground::{self, Surface};
use super::light::{Light, MAX_SHADOW_M};
use super::roads::Roads;
use super::scene::{Building, Scene, Tree};
use super::sensor::Sensor;
use super::shading::{self, Wall, TRUNK};
use super::shadow::{Blob, Caster, RowSpans};
use super::RenderSettings;
use crate::map::geometry::{CameraPose, RoadGeometry, Vec2};

/// Walls closer than this along the view axis are ignored (the camera is inside them).
pub(super) const NEAR_CLIP_M: f32 = 0.1;
/// Ground beyond this is plain fog.
pub(super) const FAR_GROUND_M: f32 = 3000.0;
pub(super) const TRUNK_RADIUS_M: f32 = 0.18;
/// Horizon row as a fraction of the image height (slightly above the middle).
const HORIZON: f32 = 0.47;
/// Shadows falling further than this from the camera are not looked for (they are small and
/// deep in the haze by then), metres.
const SHADOW_RANGE_M: f32 = 150.0;
/// Parked cars darken the ground around them by this much (the sky is hidden under and beside
/// them), out to this far beyond their outline.
pub(super) const CONTACT_SHADOW: f32 = 0.45;
const CONTACT_MARGIN_M: f32 = 0.25;
/// A parked car's shadow is thrown by a box this tall (the cabin is narrower than the body).
const CAR_SHADOW_HEIGHT_M: f32 = 1.3;
/// Shadow spans starting nearer than this are clipped here (the row of depth 0 is infinite).
pub(super) const NEAREST_SHADOW_M: f32 = 1e-3;
/// Reflectance of a wet road seen straight down; it rises to 1 at grazing angles (Schlick).
/// Above still water's 0.02: ripples and the film on rough asphalt send more light back.
pub(super) const WATER_REFLECTANCE: f32 = 0.08;
/// Share of the light a wet road's mirror image keeps.
pub(super) const MIRROR_TINT: f32 = 0.85;
/// Rough asphalt smears its mirror image vertically over this many rows.
pub(super) const MIRROR_BLUR_ROWS: usize = 3;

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
    // Shared with the renderer's [`Renderer::halved`] copy.
    pub(super) roads: Arc<Roads>,
    pub(super) scene: Arc<Scene>,
    pub(super) slots: Arc<Slots>,
    pub(super) lens: Lens,
    pub(super) seed: u32,
}

impl Renderer {
    pub fn new(geom: &RoadGeometry, s: &RenderSettings) -> Renderer {
        let roads = Roads::new(geom);
        let scene = Scene::build(&roads, s.seed);
        let slots = Slots::new(&roads, &scene.trees);
        Renderer {
            roads: Arc::new(roads),
            scene: Arc::new(scene),
            slots: Arc::new(slots),
            lens: Lens::new(s),
            seed: (s.seed ^ (s.seed >> 32)) as u32,
        }
    }

    /// The same town seen through [`Lens::halved`].
    pub(super) fn halved(&self) -> Renderer {
        Renderer {
            roads: Arc::clone(&self.roads),
            scene: Arc::clone(&self.scene),
            slots: Arc::clone(&self.slots),
            lens: self.lens.halved(),
            seed: self.seed,
        }
    }

    /// The view from `pose` (a node's pose) under `condition`. Same inputs => same bytes.
    pub fn render(&self, pose: &CameraPose, condition: &Condition) -> GrayImage {
        let camera = condition.camera(pose);
        let light = Light::of(condition);
        let town = Town { roads: &self.roads, scene: &self.scene, slots: &self.slots, seed: self.seed };
        View::new(town, &self.lens, &camera, &light, condition).render(&Sensor::of(condition))
    }
}

/// What a view is rendered from, besides the lens and the light.
pub(super) struct Town<'a> {
    pub(super) roads: &'a Roads,
    pub(super) scene: &'a Scene,
    pub(super) slots: &'a Slots,
    pub(super) seed: u32,
}

/// Image geometry shared by all views of one call.
pub(super) struct Lens {
    pub(super) width: u32,
    pub(super) height: u32,
    /// Focal length in pixels (square pixels, so it serves both axes).
    pub(super) focal: f32,
    pub(super) horizon: f32,
    pub(super) camera_height: f32,
    /// Image x of the optical axis (half the width, except on a [`Lens::halved`] lens whose
    /// full-resolution width is odd).
    pub(super) centre_x: f32,
}

impl Lens {
    pub(super) fn new(s: &RenderSettings) -> Lens {
        let fov = if s.fov_deg.is_finite() { s.fov_deg.clamp(1.0, 179.0) } else { 120.0 };
        let camera_height = if s.camera_height_m.is_finite() { s.camera_height_m.max(0.1) } else { 1.6 };
        Lens {
            width: s.width,
            height: s.height,
            focal: (0.5 * s.width.max(1) as f32) / (0.5 * fov.to_radians()).tan(),
            horizon: HORIZON * s.height as f32,
            camera_height,
            centre_x: 0.5 * s.width as f32,
        }
    }

    /// The same camera at half the resolution each way: pixel `(x, y)` covers pixels `2x..2x+2`
    /// and `2y..2y+2` of this lens (a last odd column or row is left out).
    pub(super) fn halved(&self) -> Lens {
        Lens {
            width: self.width / 2,
            height: self.height / 2,
            focal: 0.5 * self.focal,
            horizon: 0.5 * self.horizon,
            camera_height: self.camera_height,
            centre_x: 0.5 * self.centre_x,
        }
    }

    /// Image rows whose centres lie in `[from, to)`.
    pub(super) fn rows(&self, from: f32, to: f32) -> std::ops::Range<usize> {
        let clamp = |y: f32| (y - 0.5).ceil().clamp(0.0, self.height as f32) as usize;
        clamp(from)..clamp(to)
    }

    /// Image row of a point `z` metres high at forward depth `depth`.
    pub(super) fn row_of(&self, z: f32, depth: f32) -> f32 {
        self.horizon + (self.camera_height - z) * self.focal / depth
    }

    /// Height in metres seen at image row centre `yc` on something at forward depth `depth`.
    fn z_at(&self, yc: f32, depth: f32) -> f32 {
        self.camera_height - (yc - self.horizon) * depth / self.focal
    }
}

/// Where a column's ray enters a building.
pub(super) struct Hit<'a> {
    /// Forward depth of the entry point (the ray is `pos + depth * d`, `d` has unit forward part).
    pub(super) depth: f32,
    pub(super) wall: Wall<'a>,
    pub(super) tangent: Vec2,
    pub(super) u: f32,
}

pub(super) struct View<'a> {
    pub(super) roads: &'a Roads,
    pub(super) lens: &'a Lens,
    pub(super) light: &'a Light,
    pub(super) pos: Vec2,
    pub(super) fwd: Vec2,
    pub(super) right: Vec2,
    pub(super) buildings: Vec<&'a Building>,
    pub(super) trees: Vec<&'a Tree>,
    pub(super) cars: Vec<Car>,
    pub(super) shadows: Shadows,
    pub(super) seed: u32,
}

/// Everything that throws a shadow into one view.
#[derive(Default)]
pub(super) struct Shadows {
    /// Sun shadows of boxes (buildings, cars) and of tree crowns, and their depth.
    pub(super) boxes: Vec<Caster>,
    pub(super) crowns: Vec<Blob>,
    pub(super) sun_depth: f32,
    /// The dark ground around parked cars.
    pub(super) contact: Vec<Caster>,
}

/// Per-column working memory, kept between columns so no column allocates.
#[derive(Default)]
struct Scratch<'h> {
    hits: Vec<Hit<'h>>,
    sun: RowSpans,
    contact: RowSpans,
}

impl<'a> View<'a> {
    pub(super) fn new(town: Town<'a>, lens: &'a Lens, pose: &CameraPose, light: &'a Light, condition: &Condition) -> View<'a> {
        let fwd = Vec2::from_heading(pose.heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        let pos = pose.position;
        // Inward normals of the two side planes of the view frustum: a bounding circle that lies
        // outside either cannot be hit by any column's ray.
        let half_fov = (lens.centre_x.max(lens.width as f32 - lens.centre_x) / lens.focal).atan();
        let (sin, cos) = half_fov.sin_cos();
        let sides = [fwd.scale(sin).add(right.scale(cos)), fwd.scale(sin).sub(right.scale(cos))];
        let visible = |c: Vec2, r: f32| sides.iter().all(|n| c.sub(pos).dot(*n) > -r);
        let cars = town.slots.park(condition, pose, visible);
        let shadows = Shadows::new(town.scene, &cars, light, |c: Vec2, r: f32| {
            visible(c, r) && c.sub(pos).length() < SHADOW_RANGE_M + r
        });
        View {
            roads: town.roads,
            lens,
            light,
            pos,
            fwd,
            right,
            buildings: town.scene.buildings.iter().filter(|b| visible(b.centre, b.half.length())).collect(),
            trees: town.scene.trees.iter().filter(|t| visible(t.pos, t.radius)).collect(),
            cars,
            shadows,
            seed: town.seed,
        }
    }

    fn render(&self, sensor: &Sensor) -> GrayImage {
        let lens = self.lens;
        let (cols, rows) = (lens.width as usize, lens.height as usize);
        let mut img = GrayImage::new(lens.width, lens.height);
        let pixels: &mut [u8] = &mut img;
        let (mut value, mut depth) = (vec![0.0f32; rows], vec![f32::INFINITY; rows]);
        let mut scratch = Scratch::default();
        let plain = sensor.is_plain();
        for x in 0..lens.width {
            let d = self.fwd.add(self.right.scale((x as f32 + 0.5 - lens.centre_x) / lens.focal));
            self.column(d, &mut scratch, &mut value, &mut depth);
            let column = pixels[x as usize..].iter_mut().step_by(cols).zip(&value);
            if plain {
                for (px, v) in column {
                    *px = (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
                }
            } else {
                for (y, (px, v)) in column.enumerate() {
                    *px = sensor.byte(*v, x, y as u32);
                }
            }
        }
        img
    }

    /// Fills one column's brightness and forward depth per row, for the ray direction `d`.
    fn column<'h>(&'h self, d: Vec2, scratch: &mut Scratch<'h>, value: &mut [f32], depth: &mut [f32]) {
        let lens = self.lens;
        let k = d.length();
        let hits = &mut scratch.hits;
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
        let toward_sun = d.scale(1.0 / k).dot(self.light.sun);
        for y in lens.rows(f32::NEG_INFINITY, open_above.min(lens.horizon)) {
            let tan_elev = (lens.horizon - (y as f32 + 0.5)) / lens.focal;
            value[y] =
                shading::sky(tan_elev, |dist| self.pos.add(d.scale(dist)), self.seed, &self.light.sky, toward_sun);
            depth[y] = f32::INFINITY;
        }
        let ground_to = hits.first().map_or(FAR_GROUND_M, |h| h.depth);
        let shaded = self.shadow_spans(d, ground_to, &mut scratch.sun, &mut scratch.contact);
        let ground_rows = lens.rows(ground_from.max(lens.horizon), f32::INFINITY);
        let mirror_below = ground_rows.start;
        for y in ground_rows {
            let yc = y as f32 + 0.5;
            let Some((surface, t)) = self.ground(d, yc) else {
                value[y] = self.light.fog_colour;
                depth[y] = FAR_GROUND_M;
                continue;
            };
            let mut v = surface.value * self.light.level;
            if shaded {
                v *= (1.0 - self.shadows.sun_depth * scratch.sun.coverage(y as f32))
                    * (1.0 - CONTACT_SHADOW * scratch.contact.coverage(y as f32));
            }
            if surface.gloss > 0.0 {
                v = self.mirror(v, &surface, yc, mirror_below, value, depth);
            }
            value[y] = self.light.fog(t * k).apply(v);
            depth[y] = t;
        }
        for car in &self.cars {
            self.car(car, d, k, value, depth);
        }
        let sun_side = self.light.tree_sun_side * Vec2::new(-d.y, d.x).scale(1.0 / k).dot(self.light.sun);
        for tree in &self.trees {
            self.tree(tree, d, k, sun_side, value, depth);
        }
    }

    /// Collects the image rows of this column's ground that lie in shadow, for ground seen up to
    /// forward depth `ground_to`; false when nothing is shadowed.
    pub(super) fn shadow_spans(&self, d: Vec2, ground_to: f32, sun: &mut RowSpans, contact: &mut RowSpans) -> bool {
        sun.clear();
        contact.clear();
        let s = &self.shadows;
        if s.boxes.is_empty() && s.crowns.is_empty() && s.contact.is_empty() {
            return false;
        }
        let lens = self.lens;
        let dn = d.normalized();
        let far = ground_to * d.length();
        // Ground at forward depth t is seen at image row `horizon + camera_height * focal / t`.
        let rows = |(from, to): (f32, f32)| {
            let to = to.min(ground_to);
            (from < to).then(|| (lens.row_of(0.0, to), lens.row_of(0.0, from.max(NEAREST_SHADOW_M))))
        };
        let near = |c: Vec2, r: f32| {
            let along = c.sub(self.pos).dot(dn);
            along + r > 0.0 && along - r < far
        };
        for c in s.boxes.iter().filter(|c| near(c.centre, c.radius)) {
            if let Some((a, b)) = c.span(self.pos, d, dn).and_then(rows) {
                sun.push(a, b);
            }
        }
        for c in s.crowns.iter().filter(|c| near(c.centre, c.reach)) {
            if let Some((a, b)) = c.span(self.pos, d, dn).and_then(rows) {
                sun.push(a, b);
            }
        }
        for c in s.contact.iter().filter(|c| near(c.centre, c.radius)) {
            if let Some((a, b)) = c.span(self.pos, d, dn).and_then(rows) {
                contact.push(a, b);
            }
        }
        sun.merge();
        contact.merge();
        !(sun.is_empty() && contact.is_empty())
    }

    /// A wet ground pixel of brightness `v` at row centre `yc` mirrors what the column shows
    /// above the horizon: the row a camera as far below the ground as this one is above would
    /// see, found from the mirrored row and the depth there; only rows above `mirror_below`
    /// (walls and sky) are read.
    pub(super) fn mirror(&self, v: f32, surface: &Surface, yc: f32, mirror_below: usize, value: &[f32], depth: &[f32]) -> f32 {
        let lens = self.lens;
        let mirrored = 2.0 * lens.horizon - yc;
        let last = mirror_below.min(value.len()).saturating_sub(1);
        let at = |row: f32| (row.max(0.0) as usize).min(last);
        let seen_depth = depth[at(mirrored)];
        let row = if seen_depth.is_finite() {
            mirrored + 2.0 * lens.camera_height * lens.focal / seen_depth
        } else {
            mirrored
        };
        let first = at(row);
        let rows = first..(first + MIRROR_BLUR_ROWS).min(last + 1);
        let n = rows.len().max(1) as f32;
        let image = value[rows].iter().sum::<f32>() / n * MIRROR_TINT;
        // Schlick's approximation, with the cosine of the angle of incidence from the slope.
        let slope = (yc - lens.horizon) / lens.focal;
        let cos = slope / (1.0 + slope * slope).sqrt();
        let reflectance = WATER_REFLECTANCE + (1.0 - WATER_REFLECTANCE) * (1.0 - cos).powi(5);
        v + (image - v) * surface.gloss * reflectance
    }

    /// Draws a parked car's body and cabin into the rows where it is nearer than what is there.
    pub(super) fn car(&self, car: &Car, d: Vec2, k: f32, value: &mut [f32], depth: &mut [f32]) {
        let lens = self.lens;
        let rel = car.centre.sub(self.pos);
        let reach = car.half().length();
        if (d.cross(rel) / k).abs() > reach || rel.dot(d) / k < -reach {
            return;
        }
        for part in car.parts() {
            let Some(hit) = part.cross(self.pos, d) else { continue };
            let fog = self.light.fog(hit.t_in * k);
            for y in lens.rows(lens.row_of(part.z1, hit.t_in), lens.row_of(part.z0, hit.t_in)) {
                if depth[y] > hit.t_in {
                    let z = lens.z_at(y as f32 + 0.5, hit.t_in);
                    value[y] = fog.apply(car.side(&part, &hit, z, self.light));
                    depth[y] = hit.t_in;
                }
            }
            if part.z1 >= lens.camera_height {
                continue;
            }
            // The top, seen from above between where the ray enters and leaves the part.
            let top = car.top(self.light);
            for y in lens.rows(lens.row_of(part.z1, hit.t_out), lens.row_of(part.z1, hit.t_in)) {
                let t = (lens.camera_height - part.z1) * lens.focal / (y as f32 + 0.5 - lens.horizon);
                if depth[y] > t {
                    value[y] = self.light.fog(t * k).apply(top);
                    depth[y] = t;
                }
            }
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
        let strip = hit.wall.strip(hit.u, du, hit.depth / lens.focal, self.light);
        let fog = self.light.fog(hit.depth * k);
        for y in rows {
            value[y] = fog.apply(strip.shade(lens.z_at(y as f32 + 0.5, hit.depth)));
            depth[y] = hit.depth;
        }
    }

    /// The ground and its forward depth seen at row centre `yc`; `None` beyond the far limit,
    /// where there is only fog.
    fn ground(&self, d: Vec2, yc: f32) -> Option<(Surface, f32)> {
        let lens = self.lens;
        let below = yc - lens.horizon;
        let t = lens.camera_height * lens.focal / below;
        if !(below > 0.0 && t < FAR_GROUND_M) {
            return None;
        }
        let g = self.pos.add(d.scale(t));
        let eu = self.right.scale(t / lens.focal);
        let ev = d.scale(t * t / (lens.camera_height * lens.focal));
        Some((ground::shade(self.roads, g, eu, ev, self.seed, self.light.wetness), t))
    }

    pub(super) fn tree(&self, tree: &Tree, d: Vec2, k: f32, sun_side: f32, value: &mut [f32], depth: &mut [f32]) {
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
        // The crown's distance along the ray is the same in every row of the column.
        let fog = self.light.fog(along);
        for y in crown.chain(trunk) {
            if depth[y] > t {
                let z = lens.z_at(y as f32 + 0.5, t);
                let c = if z < tree.crown_z - half {
                    TRUNK * self.light.level
                } else {
                    shading::crown(tree, e, z, footprint, sun_side, self.light.level)
                };
                value[y] = fog.apply(c);
                depth[y] = t;
            }
        }
    }
}

/// One slab of a box's slab test: the `t` interval where `o + t * d` lies within `[-h, h]`
/// along one axis (everything, or nothing, for a ray parallel to the slab).
pub(crate) fn slab(o: f32, d: f32, h: f32) -> Option<(f32, f32)> {
    if d.abs() < 1e-9 {
        (o.abs() <= h).then_some((f32::NEG_INFINITY, f32::INFINITY))
    } else {
        let (t1, t2) = ((-h - o) / d, (h - o) / d);
        Some((t1.min(t2), t1.max(t2)))
    }
}

/// Slab test of the ray `p + t * d` against a building's footprint: where it enters, if ahead.
pub(super) fn enter<'a>(b: &'a Building, p: Vec2, d: Vec2) -> Option<Hit<'a>> {
    let (ax, ay) = (b.axis, b.normal());
    let o = p.sub(b.centre);
    let (ox, oy, dx, dy) = (o.dot(ax), o.dot(ay), d.dot(ax), d.dot(ay));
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

impl Shadows {
    /// The shadows the condition's sun throws (none without cast shadows) and the contact
    /// shadows of the cars, keeping only those `wanted(centre, radius)` lets through.
    fn new(scene: &Scene, cars: &[Car], light: &Light, wanted: impl Fn(Vec2, f32) -> bool) -> Shadows {
        let contact = cars
            .iter()
            .map(|c| {
                let half = c.half().add(Vec2::new(CONTACT_MARGIN_M, CONTACT_MARGIN_M));
                Caster::boxed(c.centre, c.axis, half, 0.0, Vec2::new(0.0, 0.0), 0.0)
            })
            .collect();
        let Some(sun) = light.shadow.as_ref().filter(|s| s.depth > 0.0) else {
            return Shadows { contact, ..Shadows::default() };
        };
        let throw = |centre, axis, half, height| Caster::boxed(centre, axis, half, height, sun.per_metre, MAX_SHADOW_M);
        let buildings = scene.buildings.iter().map(|b| throw(b.centre, b.axis, b.half, b.height));
        let parked = cars.iter().map(|c| throw(c.centre, c.axis, c.half(), CAR_SHADOW_HEIGHT_M));
        let crowns = scene
            .trees
            .iter()
            .map(|t| Blob::crown(t.pos.add(sun.offset(t.crown_z)), t.radius, sun.toward_sun, sun.stretch));
        Shadows {
            boxes: buildings.chain(parked).filter(|c| wanted(c.centre, c.radius)).collect(),
            crowns: crowns.filter(|c| wanted(c.centre, c.reach)).collect(),
            sun_depth: sun.depth,
            contact,
        }
    }
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("buildings", &self.scene.buildings.len())
            .field("trees", &self.scene.trees.len())
            .finish()
    }
}
