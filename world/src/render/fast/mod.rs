//! A faster renderer that draws exactly the reference renderer's bytes.
//!
//! [`Renderer`](super::Renderer) (`view.rs`) is the definition of the pictures: it walks the
//! image column by column and shades every pixel on its own. [`FastRenderer`] draws the same
//! pictures, byte for byte, by organising the same per-pixel arithmetic differently:
//!
//! - **Per-row tables** (`tables.rs`): for a flat ground plane everything about a row that does
//!   not involve the column (the ground's forward depth, the footprint's row step, the sky's
//!   elevation terms, the mirror's reflectance) is worked out once per renderer.
//! - **Column pass** (`columns.rs`): rays, building hits (each column tests only the buildings
//!   whose projection covers it, `cull.rs`), walls (`walls.rs`, shaded several rows at a time),
//!   where sky and ground begin, and shadow factors per ground pixel.
//! - **Row pass**: sky (`sky.rs`) and ground (`ground.rs`) several neighbouring pixels of a row
//!   at a time, where they share one row's constants and, for the ground, one grid cell's road
//!   segments.
//! - **Objects**: parked cars and trees, drawn by the reference's own code on the few columns
//!   they touch.
//! - **Sensor** (`sensor.rs`): bytes a row at a time, noise hash included.
//!
//! Every pixel still goes through the same IEEE f32 operations in the same order, with the same
//! library functions (`exp`, `powi`, `sqrt`), as in the reference; see `lanes.rs` for how the
//! lane-wise code stays exact. Buffers live in a per-thread scratch, so a view allocates only the
//! reference's few small per-view lists (buildings, trees and cars in view, shadow casters).
//!
//! Two settings trade those bytes for time under drawn conditions (the reference condition, the
//! fixed world's, is always drawn exactly): [`GroundShading::Interpolated`] (`sparse.rs`) and
//! [`Resolution::Half`], which runs every pass above on the same town seen through a lens of half
//! the resolution and half the focal length (`Lens::halved`: each of its pixels looks through
//! the middle of a 2 × 2 block, and its footprints, which the ground and the walls filter over,
//! cover the block), then the sensor on every pixel of the full picture, each pixel's exposure
//! and noise applied to its block's brightness. A quarter of the shading, for pictures that the
//! network sees averaged over 4 × 4 blocks anyway.
//!
//! [`FastRenderer::render_pooled`] writes only those blocks' bytes: the sensor runs a row of the
//! picture at a time into a row of bytes that is added into the blocks' column sums, so a world
//! whose pictures are only ever seen pooled never makes the whole picture.

mod columns;
mod cull;
mod ground;
mod lanes;
mod sensor;
mod shadows;
mod sky;
mod sparse;
mod tables;
mod trees;
mod walls;

#[cfg(test)]
mod tests;

use std::cell::RefCell;

use image::GrayImage;

use super::condition::Condition;
use super::light::Light;
use super::sensor::Sensor;
use super::shadow::RowSpans;
use super::view::{Renderer, Town, View};
use super::RenderSettings;
use crate::map::geometry::{CameraPose, RoadGeometry};

/// Renders the front view of each pose under the reference condition: exactly the images of
/// [`super::render_views`] (the reference renderer's), drawn by a [`FastRenderer`].
pub fn render_views(geom: &RoadGeometry, poses: &[CameraPose], s: &RenderSettings) -> Vec<GrayImage> {
    if poses.is_empty() {
        return Vec::new();
    }
    let r = FastRenderer::new(geom, s);
    let reference = Condition::reference();
    poses.iter().map(|p| r.render(p, &reference)).collect()
}

/// A map's town built once, rendered fast under any [`Condition`]: the same bytes as
/// [`Renderer::render`] for the same inputs.
pub struct FastRenderer {
    reference: Renderer,
    rows: Vec<tables::Row>,
    ground: GroundShading,
    /// The town through the halved lens, with its row tables, when drawn conditions are shaded
    /// at [`Resolution::Half`].
    half: Option<(Renderer, Vec<tables::Row>)>,
}

/// At what resolution [`FastRenderer`] shades drawn conditions (the reference condition is
/// always shaded at full resolution, so the fixed world's pictures never change).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resolution {
    /// Every pixel shaded on its own.
    #[default]
    Full,
    /// One brightness shaded per 2 × 2 pixels, through a lens of half the focal length (so
    /// every footprint and coverage covers the four), then the sensor's exposure and per-pixel
    /// noise applied to each pixel: a quarter of the shading for pictures that are seen pooled
    /// by an even factor, measured against the reference in `bench render`.
    Half,
    /// `Half` where the pictures are seen pooled by an even factor, `Full` elsewhere
    /// ([`Resolution::resolve`]); a renderer given it unresolved shades in full.
    Auto,
}

impl Resolution {
    /// This setting for pictures seen averaged over `downsample` × `downsample` blocks.
    pub fn resolve(self, downsample: u32) -> Resolution {
        match self {
            Resolution::Auto if downsample % 2 == 0 => Resolution::Half,
            Resolution::Auto => Resolution::Full,
            set => set,
        }
    }
}

/// How [`FastRenderer`] shades the ground under drawn conditions (the reference condition's
/// ground is always exact, so the fixed world's pictures never change).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroundShading {
    /// Every ground pixel by the reference's arithmetic: the reference renderer's bytes.
    #[default]
    Exact,
    /// About a third of the ground pixels exact, the rest interpolated between exact neighbours
    /// that agree (`sparse.rs`): other bytes for drawn conditions, measured in `bench render`.
    Interpolated,
}

/// Working memory of one view, kept between views (per thread) so a view allocates no buffers.
#[derive(Default)]
pub(crate) struct Scratch {
    /// Brightness and forward depth of every pixel, row-major.
    value: Vec<f32>,
    depth: Vec<f32>,
    /// Shadow factor of ground pixels in shaded columns, row-major.
    shadow: Vec<f32>,
    /// Per column: ray direction, its length, the sky's glow factor, the first row that is not
    /// sky, the first ground row, whether its ground has shadows.
    dx: Vec<f32>,
    dy: Vec<f32>,
    k: Vec<f32>,
    glow: Vec<f32>,
    sky_end: Vec<u32>,
    ground_from: Vec<u32>,
    shaded: Vec<bool>,
    /// The sparse ground's surfaces (brightness before light, gloss) and its list of columns.
    surf: Vec<f32>,
    gloss: Vec<f32>,
    list: Vec<usize>,
    /// One output row's values, when the view was shaded at half resolution.
    row: Vec<f32>,
    /// One output row's bytes and its columns' sums, when only the pooled view is written.
    bytes: Vec<u8>,
    sums: Vec<u32>,
    /// One column's values, for walls and for cars and trees.
    col_value: Vec<f32>,
    col_depth: Vec<f32>,
    lists: cull::ColumnLists,
    casters: shadows::CasterLists,
    ground_spans: ground::GroundSpans,
    trees: cull::ColumnLists,
    sun: RowSpans,
    contact: RowSpans,
}

impl Scratch {
    fn fit(&mut self, w: usize, h: usize) {
        let n = w * h;
        self.value.resize(n, 0.0);
        self.depth.resize(n, 0.0);
        self.shadow.resize(n, 1.0);
        self.surf.resize(n, 0.0);
        self.gloss.resize(n, 0.0);
        for v in [&mut self.dx, &mut self.dy, &mut self.k, &mut self.glow] {
            v.resize(w, 0.0);
        }
        self.sky_end.resize(w, 0);
        self.ground_from.resize(w, 0);
        self.shaded.resize(w, false);
        self.col_value.resize(h, 0.0);
        self.col_depth.resize(h, 0.0);
    }
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl FastRenderer {
    pub fn new(geom: &RoadGeometry, s: &RenderSettings) -> FastRenderer {
        let reference = Renderer::new(geom, s);
        let rows = tables::rows(&reference.lens);
        FastRenderer { reference, rows, ground: GroundShading::Exact, half: None }
    }

    /// The same renderer shading drawn conditions at `resolution`.
    pub fn with_resolution(mut self, resolution: Resolution) -> FastRenderer {
        self.half = match resolution {
            Resolution::Full | Resolution::Auto => None,
            Resolution::Half => {
                let half = self.reference.halved();
                let rows = tables::rows(&half.lens);
                Some((half, rows))
            }
        };
        self
    }

    /// At what resolution drawn conditions are shaded.
    pub fn resolution(&self) -> Resolution {
        if self.half.is_some() {
            Resolution::Half
        } else {
            Resolution::Full
        }
    }

    /// The same renderer with its ground under drawn conditions shaded as `ground` says.
    pub fn with_ground(mut self, ground: GroundShading) -> FastRenderer {
        self.ground = ground;
        self
    }

    /// How the ground is shaded under drawn conditions.
    pub fn ground(&self) -> GroundShading {
        self.ground
    }

    /// The reference renderer of the same town (for comparisons and benchmarks).
    pub fn reference(&self) -> &Renderer {
        &self.reference
    }

    /// Image width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.reference.lens.width, self.reference.lens.height)
    }

    /// The view from `pose` under `condition`, as [`Renderer::render`] draws it.
    pub fn render(&self, pose: &CameraPose, condition: &Condition) -> GrayImage {
        let (w, h) = self.size();
        let mut img = GrayImage::new(w, h);
        self.render_into(pose, condition, &mut img);
        img
    }

    /// Renders into `out`, `width * height` bytes, row-major (the bytes of [`Self::render`]).
    pub fn render_into(&self, pose: &CameraPose, condition: &Condition, out: &mut [u8]) {
        SCRATCH.with(|s| self.render_with(&mut s.borrow_mut(), pose, condition, Target::Picture(out), wide_lanes(), &mut Untimed));
    }

    /// Writes only the view's pooled bytes into `out`, `(height / k) * (width / k)` of them:
    /// exactly [`crate::pooled::pool`] of [`Self::render_into`]'s picture, made a row of the
    /// picture at a time without the whole picture (what a world whose pictures are seen pooled
    /// draws each visit).
    pub fn render_pooled(&self, pose: &CameraPose, condition: &Condition, k: u32, out: &mut [u8]) {
        let target = if k == 1 { Target::Picture(out) } else { Target::Pooled(k, out) };
        SCRATCH.with(|s| self.render_with(&mut s.borrow_mut(), pose, condition, target, wide_lanes(), &mut Untimed));
    }

    /// [`Self::render`] on the baseline SSE2 path even where AVX2 is there (for the tests).
    #[cfg(test)]
    pub(crate) fn render_baseline(&self, pose: &CameraPose, condition: &Condition) -> GrayImage {
        let (w, h) = self.size();
        let mut img = GrayImage::new(w, h);
        SCRATCH.with(|s| self.render_with(&mut s.borrow_mut(), pose, condition, Target::Picture(&mut img), false, &mut Untimed));
        img
    }

    /// [`Self::render_pooled`] on the baseline SSE2 path (for the tests).
    #[cfg(test)]
    pub(crate) fn render_pooled_baseline(&self, pose: &CameraPose, condition: &Condition, k: u32, out: &mut [u8]) {
        SCRATCH.with(|s| self.render_with(&mut s.borrow_mut(), pose, condition, Target::Pooled(k, out), false, &mut Untimed));
    }

    /// [`Self::render_into`], timing each pass of the view (for `bench render`): the same bytes.
    pub fn render_timed(&self, pose: &CameraPose, condition: &Condition, out: &mut [u8]) -> PassTimes {
        self.timed(pose, condition, Target::Picture(out))
    }

    /// [`Self::render_pooled`], timing each pass of the view: the same bytes.
    pub fn render_pooled_timed(&self, pose: &CameraPose, condition: &Condition, k: u32, out: &mut [u8]) -> PassTimes {
        self.timed(pose, condition, Target::Pooled(k, out))
    }

    fn timed(&self, pose: &CameraPose, condition: &Condition, target: Target) -> PassTimes {
        let mut clock = Timed { times: PassTimes { ground_exact_share: 1.0, ..PassTimes::default() } };
        SCRATCH.with(|s| self.render_with(&mut s.borrow_mut(), pose, condition, target, wide_lanes(), &mut clock));
        clock.times
    }

    fn render_with<C: Clock>(&self, s: &mut Scratch, pose: &CameraPose, condition: &Condition, out: Target, wide: bool, clock: &mut C) {
        let (ow, oh) = self.size();
        match &out {
            Target::Picture(out) => assert_eq!(out.len(), ow as usize * oh as usize, "render_into needs width * height bytes"),
            Target::Pooled(k, out) => {
                assert!(*k >= 1, "a pool factor is at least 1");
                assert_eq!(out.len(), (ow / k) as usize * (oh / k) as usize, "render_pooled needs (width / k) * (height / k) bytes");
            }
        }
        // The interpolated ground's exact pixels keep their distance in the full picture.
        let (r, rows, spacing) = match &self.half {
            Some((half, rows)) if *condition != Condition::reference() => (half, &rows[..], sparse::HALF_SPACING),
            _ => (&self.reference, &self.rows[..], sparse::SPACING),
        };
        let lens = &r.lens;
        let (w, h) = (lens.width as usize, lens.height as usize);
        if w == 0 || h == 0 {
            out.into_bytes().fill(0);
            return;
        }
        let started = clock.now();
        s.fit(w, h);
        s.row.resize(ow as usize, 0.0);
        let camera = condition.camera(pose);
        let light = Light::of(condition);
        let town = Town { roads: &r.roads, scene: &r.scene, slots: &r.slots, seed: r.seed };
        let view = View::new(town, lens, &camera, &light, condition);
        let sensor = Sensor::of(condition);
        let sparse = (self.ground == GroundShading::Interpolated && *condition != Condition::reference()).then_some(spacing);
        clock.add(|t| &mut t.setup_ms, started);
        #[cfg(target_arch = "x86_64")]
        if wide {
            // SAFETY: the CPU has AVX2 (checked at run time just above).
            unsafe { passes_avx2(&view, rows, &sensor, sparse, s, (ow as usize, oh as usize), out, clock) };
            return;
        }
        passes(&view, rows, &sensor, sparse, s, (ow as usize, oh as usize), out, clock);
    }
}

/// Where a view's bytes go.
pub(crate) enum Target<'a> {
    /// The picture: `width * height` bytes.
    Picture(&'a mut [u8]),
    /// Only the picture pooled by a factor `k`: `(height / k) * (width / k)` bytes, each block's
    /// rounded mean as [`crate::pooled::pool`] computes it (a partial last block dropped).
    Pooled(u32, &'a mut [u8]),
}

impl<'a> Target<'a> {
    fn into_bytes(self) -> &'a mut [u8] {
        match self {
            Target::Picture(out) | Target::Pooled(_, out) => out,
        }
    }
}

/// Whether the lane-wise passes run with AVX2 (eight f32 lanes in one register) rather than
/// the baseline SSE2 (two registers of four); `NAVRL_RENDER_SSE2=1` forces the baseline (the
/// tests check both paths directly). The bytes are the same either way: the code is the same,
/// and without fused multiply-adds (Rust never contracts) wider registers do the same IEEE
/// operations per lane.
fn wide_lanes() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static WIDE: OnceLock<bool> = OnceLock::new();
        *WIDE.get_or_init(|| std::env::var_os("NAVRL_RENDER_SSE2").is_none() && is_x86_feature_detected!("avx2"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Which lane-wise code [`FastRenderer`] runs on this machine: `avx2` or `sse2`.
pub fn lanes_name() -> &'static str {
    if wide_lanes() {
        "avx2"
    } else {
        "sse2"
    }
}

/// Every pass of one view, from the rays to the bytes.
#[inline(always)]
fn passes_inline<C: Clock>(view: &View, rows: &[tables::Row], sensor: &Sensor, sparse: Option<usize>, s: &mut Scratch, size: (usize, usize), out: Target, clock: &mut C) {
    let w = view.lens.width as usize;
    let started = clock.now();
    let shadows = columns::walls_and_spans(view, s);
    clock.add(|t| &mut t.columns_ms, started);
    columns::sky_and_ground(view, rows, shadows, sparse, s, clock);
    let started = clock.now();
    columns::cars_and_trees(view, s);
    clock.add(|t| &mut t.objects_ms, started);
    let started = clock.now();
    sensor_pass(sensor, s, w, size, out);
    clock.add(|t| &mut t.sensor_ms, started);
}

/// [`passes_inline`] for the baseline x86-64 (SSE2).
fn passes<C: Clock>(view: &View, rows: &[tables::Row], sensor: &Sensor, sparse: Option<usize>, s: &mut Scratch, size: (usize, usize), out: Target, clock: &mut C) {
    passes_inline(view, rows, sensor, sparse, s, size, out, clock)
}

/// [`passes_inline`] compiled for AVX2, chosen at run time; the binary still runs on any x86-64.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn passes_avx2<C: Clock>(view: &View, rows: &[tables::Row], sensor: &Sensor, sparse: Option<usize>, s: &mut Scratch, size: (usize, usize), out: Target, clock: &mut C) {
    passes_inline(view, rows, sensor, sparse, s, size, out, clock)
}

/// The sensor over the shaded brightness (`w` values a row: the picture's width, or half of
/// it when shaded at half resolution), into the picture of `size` (width, height) or straight
/// into its pooled blocks.
#[inline(always)]
fn sensor_pass(sensor: &Sensor, s: &mut Scratch, w: usize, size: (usize, usize), out: Target) {
    let (fw, fh) = size;
    let Scratch { value, row, bytes, sums, .. } = s;
    let h = value.len() / w;
    match out {
        Target::Picture(out) => {
            for (y, px) in out.chunks_exact_mut(fw).enumerate() {
                sensor::row(sensor, y as u32, picture_row(value, row, w, h, y), px);
            }
        }
        Target::Pooled(k, out) => {
            let k = k as usize;
            let (pw, area) = (fw / k, (k * k) as u32);
            if out.is_empty() {
                return;
            }
            bytes.resize(fw, 0);
            sums.resize(fw, 0);
            // Column sums over the block's rows first (lane-wise), then each block's k columns;
            // the same integer sums and round-half-up division as `pool`, so the same bytes.
            // The rows below the last whole block are not drawn.
            for (oy, o) in out.chunks_exact_mut(pw).enumerate().take(fh / k) {
                sums.fill(0);
                for y in oy * k..(oy + 1) * k {
                    sensor::row(sensor, y as u32, picture_row(value, row, w, h, y), bytes);
                    for (sum, &b) in sums.iter_mut().zip(bytes.iter()) {
                        *sum += b as u32;
                    }
                }
                for (o, block) in o.iter_mut().zip(sums.chunks_exact(k)) {
                    *o = ((block.iter().sum::<u32>() + area / 2) / area) as u8;
                }
            }
        }
    }
}

/// The brightness of picture row `y`: the shaded row itself, or, shaded at half resolution
/// (`w` narrower than `row`), its half row spread over the full row, each value over its 2 × 2
/// pixels.
#[inline(always)]
fn picture_row<'a>(value: &'a [f32], row: &'a mut [f32], w: usize, h: usize, y: usize) -> &'a [f32] {
    if w == row.len() {
        return &value[y * w..][..w];
    }
    let v = &value[(y / 2).min(h - 1) * w..][..w];
    for (x, o) in row.iter_mut().enumerate() {
        *o = v[(x / 2).min(w - 1)];
    }
    row
}

/// Milliseconds one view spent in each pass of [`FastRenderer`] (`bench render`'s breakdown).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PassTimes {
    /// Condition, camera, light and the view's lists of what is in sight.
    pub setup_ms: f64,
    /// The column pass: rays, building hits, walls, where sky and ground begin, shadows.
    pub columns_ms: f64,
    /// Sky pixels (row pass).
    pub sky_ms: f64,
    /// Ground pixels (row pass): road coverage, ground noise, fog, shadows, the wet mirror.
    pub ground_ms: f64,
    /// Parked cars and trees.
    pub objects_ms: f64,
    /// The sensor: exposure, noise and the bytes.
    pub sensor_ms: f64,
    /// Not a time: the share of the ground pixels nearer than the far limit that were shaded
    /// exactly (1 with [`GroundShading::Exact`] or under the reference condition).
    pub ground_exact_share: f64,
}

impl PassTimes {
    /// Each pass's field, in the order of the passes.
    pub const PASSES: [fn(&mut PassTimes) -> &mut f64; 6] =
        [|t| &mut t.setup_ms, |t| &mut t.columns_ms, |t| &mut t.sky_ms, |t| &mut t.ground_ms, |t| &mut t.objects_ms, |t| &mut t.sensor_ms];

    pub fn total_ms(&self) -> f64 {
        let mut t = *self;
        Self::PASSES.iter().map(|field| *field(&mut t)).sum()
    }
}

/// Where the passes report their time, into one field of [`PassTimes`]. The untimed
/// renderer's clock is a unit type whose `add` is empty, so its passes compile to the code
/// without any timing.
pub(crate) trait Clock {
    type Mark: Copy;
    fn now(&self) -> Self::Mark;
    fn add(&mut self, _pass: fn(&mut PassTimes) -> &mut f64, _since: Self::Mark) {}
    /// The interpolated ground shaded `exact` of its `pixels` exactly.
    fn ground_pixels(&mut self, _exact: usize, _pixels: usize) {}
}

pub(crate) struct Untimed;

impl Clock for Untimed {
    type Mark = ();
    #[inline(always)]
    fn now(&self) {}
}

struct Timed {
    times: PassTimes,
}

impl Clock for Timed {
    type Mark = std::time::Instant;
    fn now(&self) -> std::time::Instant {
        std::time::Instant::now()
    }
    fn add(&mut self, pass: fn(&mut PassTimes) -> &mut f64, since: std::time::Instant) {
        *pass(&mut self.times) += since.elapsed().as_secs_f64() * 1e3;
    }
    fn ground_pixels(&mut self, exact: usize, pixels: usize) {
        self.times.ground_exact_share = exact as f64 / pixels.max(1) as f64;
    }
}

impl std::fmt::Debug for FastRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FastRenderer").field("reference", &self.reference).finish()
    }
}
