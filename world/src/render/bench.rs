//! Side-by-side timing of the reference renderer and [`FastRenderer`] (`./launch.sh bench
//! render` and `cargo run -p world --release --example bench_render`).
//!
//! The reference renderer, the fast renderer with its exact ground and the fast renderer with
//! its interpolated ground ([`GroundShading`]) draw the same views in one run, each view timed on
//! its own and the order rotating from view to view, so drift in the machine's speed (other
//! work on shared cores) falls on all three alike. The exact fast pictures are compared with the
//! reference's byte for byte, the interpolated ones measured against them (mean absolute grey
//! level, share of pixels off by more than 8). The half-resolution renderer is timed as a world
//! seen pooled runs it, writing only the pooled view ([`FastRenderer::render_pooled`]), and its
//! pooled bytes are measured against the reference's pooled. Separately timed renders of each
//! view split the fast renderers' time by pass.

use std::time::Instant;

use super::fast::PassTimes;
use super::{Condition, Family, FastRenderer, GroundShading, RenderSettings, Resolution};
use crate::map::{Map, MapError};
use crate::pooled::{pool, InputShape};

/// What to time.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// A map spec (`builtin:town02`, `generate:8x7:seed=1`, a file).
    pub map: String,
    /// Views per condition family (and for the reference condition).
    pub views: usize,
    pub settings: RenderSettings,
    /// Average-pool factor the pictures are also compared at (the network input's
    /// `model.downsample`).
    pub pool: u32,
}

impl BenchOptions {
    /// The full run: 200 views per row (1000 under drawn conditions), cycling through Town
    /// 02's 32 nodes.
    pub fn full() -> BenchOptions {
        BenchOptions { map: "builtin:town02".into(), views: 200, settings: RenderSettings::default(), pool: 4 }
    }

    /// A short run: one round of Town 02's nodes per row.
    pub fn quick() -> BenchOptions {
        BenchOptions { views: 32, ..BenchOptions::full() }
    }
}

/// Milliseconds per view: median and the 10th and 90th percentiles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub median_ms: f64,
    pub p10_ms: f64,
    pub p90_ms: f64,
}

impl Spread {
    fn of(mut ms: Vec<f64>) -> Spread {
        ms.sort_by(f64::total_cmp);
        let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
        Spread { median_ms: at(0.5), p10_ms: at(0.1), p90_ms: at(0.9) }
    }
}

/// One condition kind's timings.
#[derive(Clone, Debug)]
pub struct BenchRow {
    /// `reference` or a family's name.
    pub conditions: String,
    pub views: usize,
    pub reference: Spread,
    pub fast: Spread,
    /// Median reference time over median fast time.
    pub speedup: f64,
    /// Views whose fast pictures (the timed one and the one split by pass) were not both
    /// byte-identical to the reference's (0 expected).
    pub differing_views: usize,
    /// The fast renderer's median milliseconds in each pass (from its timed renders).
    pub passes: PassTimes,
    /// The fast renderer with its ground interpolated: times, by pass, and its pictures against
    /// the reference's.
    pub interpolated: Spread,
    pub interpolated_speedup: f64,
    pub interpolated_passes: PassTimes,
    pub interpolated_difference: Difference,
    /// The same pictures pooled by [`BenchOptions::pool`], against the reference's pooled.
    pub interpolated_pooled_difference: Difference,
    /// The fast renderer shading drawn conditions at [`Resolution::Half`] (its ground
    /// interpolated) and writing only the view pooled by [`BenchOptions::pool`], as a world seen
    /// pooled draws it: times, by pass, that pooled view against the reference's pooled, and the
    /// whole picture it would give against the reference's.
    pub half: Spread,
    pub half_speedup: f64,
    pub half_passes: PassTimes,
    pub half_difference: Difference,
    pub half_pooled_difference: Difference,
}

/// How far one set of pictures is from the reference's, over all their pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Difference {
    /// Mean absolute difference, in grey levels.
    pub mean_abs: f64,
    /// Share of pixels off by more than 8 grey levels.
    pub over_8: f64,
    /// The largest difference of any pixel.
    pub max: u8,
}

/// Sums of [`Difference`] over pictures.
#[derive(Default)]
struct DifferenceSum {
    abs: u64,
    over_8: u64,
    pixels: u64,
    max: u8,
}

impl DifferenceSum {
    fn add(&mut self, want: &[u8], got: &[u8]) {
        for (&a, &b) in want.iter().zip(got) {
            let d = a.abs_diff(b);
            self.abs += u64::from(d);
            self.over_8 += u64::from(d > 8);
            self.max = self.max.max(d);
        }
        self.pixels += want.len() as u64;
    }

    fn of(&self) -> Difference {
        let n = self.pixels.max(1) as f64;
        Difference { mean_abs: self.abs as f64 / n, over_8: self.over_8 as f64 / n, max: self.max }
    }
}

impl BenchRow {
    /// The speed-up the fast renderer would have if its ground pixels cost nothing: the
    /// reference's median over the sum of the other passes' medians.
    pub fn ceiling_without_ground(&self) -> f64 {
        self.reference.median_ms / (self.passes.total_ms() - self.passes.ground_ms)
    }
}

/// The whole run.
#[derive(Clone, Debug)]
pub struct BenchReport {
    pub map: String,
    pub width: u32,
    pub height: u32,
    /// The pool factor of the pooled comparisons.
    pub pool: u32,
    /// Which lane-wise code the fast renderer ran (`avx2` or `sse2`).
    pub lanes: &'static str,
    pub rows: Vec<BenchRow>,
}

/// The order view `i` runs the reference (0), exact fast (1), interpolated fast (2) and
/// half-resolution fast (3) renderers in: each first, second, third and last in turn, forwards
/// and backwards.
fn order(i: usize) -> [u8; 4] {
    let k = (i % 4) as u8;
    let o = [k, (k + 1) % 4, (k + 2) % 4, (k + 3) % 4];
    if (i / 4) % 2 == 1 {
        [o[3], o[2], o[1], o[0]]
    } else {
        o
    }
}

/// Times the three renderers on `opts.views` views per row: the reference condition, then drawn
/// conditions of each family, cycling through the map's nodes.
pub fn run(opts: &BenchOptions) -> Result<BenchReport, MapError> {
    let map = Map::load(&opts.map)?;
    let geometry = map.geometry.as_ref().ok_or_else(|| MapError::Format {
        file: map.source.clone(),
        message: "the render benchmark needs a map with road geometry".into(),
    })?;
    let poses: Vec<_> = map.nodes.iter().filter_map(|n| n.pose).collect();
    if poses.is_empty() {
        return Err(MapError::Format { file: map.source.clone(), message: "no node has a camera pose".into() });
    }
    let fast = FastRenderer::new(geometry, &opts.settings);
    let sparse = FastRenderer::new(geometry, &opts.settings).with_ground(GroundShading::Interpolated);
    let half = FastRenderer::new(geometry, &opts.settings).with_ground(GroundShading::Interpolated).with_resolution(Resolution::Half);
    let (w, h) = fast.size();
    let shape = InputShape::new(h, w, opts.pool.max(1));
    let mut out = vec![0u8; w as usize * h as usize];
    let mut out_sparse = out.clone();
    let mut out_half = out.clone();
    let (mut pooled_want, mut pooled_got) = (vec![0u8; shape.input_len()], vec![0u8; shape.input_len()]);
    let mut pooled_half = pooled_got.clone();
    let kinds: Vec<Option<Family>> = std::iter::once(None).chain(Family::ALL.map(Some)).collect();
    let mut rows = Vec::new();
    // One untimed view of each renderer first, so none pays for warming caches and scratch.
    let warm = Condition::reference();
    let _ = fast.reference().render(&poses[0], &warm);
    fast.render_into(&poses[0], &warm, &mut out);
    sparse.render_into(&poses[0], &Condition::draw(1, &[Family::Clear]), &mut out_sparse);
    half.render_pooled(&poses[0], &Condition::draw(1, &[Family::Clear]), shape.downsample, &mut pooled_half);
    for kind in kinds {
        let (mut reference_ms, mut fast_ms, mut sparse_ms, mut half_ms, mut differing) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), 0);
        let (mut passes, mut sparse_passes, mut half_passes): (Vec<PassTimes>, Vec<PassTimes>, Vec<PassTimes>) = (Vec::new(), Vec::new(), Vec::new());
        let (mut difference, mut pooled_difference) = (DifferenceSum::default(), DifferenceSum::default());
        let (mut half_difference, mut half_pooled_difference) = (DifferenceSum::default(), DifferenceSum::default());
        for i in 0..opts.views.max(1) {
            let pose = &poses[i % poses.len()];
            let condition = match kind {
                None => Condition::reference(),
                Some(f) => Condition::draw(0xBE7C_0000 + i as u64, &[f]),
            };
            let (mut r, mut f, mut f_sparse, mut f_half, mut img) = (0.0, 0.0, 0.0, 0.0, None);
            for who in order(i) {
                let t = Instant::now();
                match who {
                    0 => {
                        img = Some(std::hint::black_box(fast.reference().render(pose, &condition)));
                        r = t.elapsed().as_secs_f64() * 1e3;
                    }
                    1 => {
                        fast.render_into(pose, &condition, &mut out);
                        std::hint::black_box(&out);
                        f = t.elapsed().as_secs_f64() * 1e3;
                    }
                    2 => {
                        sparse.render_into(pose, &condition, &mut out_sparse);
                        std::hint::black_box(&out_sparse);
                        f_sparse = t.elapsed().as_secs_f64() * 1e3;
                    }
                    _ => {
                        // What a world seen pooled draws: only the pooled view.
                        half.render_pooled(pose, &condition, shape.downsample, &mut pooled_half);
                        std::hint::black_box(&pooled_half);
                        f_half = t.elapsed().as_secs_f64() * 1e3;
                    }
                }
            }
            let img = img.expect("every order runs the reference");
            let untimed_differs = img.as_raw() != &out;
            passes.push(fast.render_timed(pose, &condition, &mut out));
            differing += usize::from(untimed_differs || img.as_raw() != &out);
            difference.add(img.as_raw(), &out_sparse);
            pool(shape, img.as_raw(), &mut pooled_want);
            pool(shape, &out_sparse, &mut pooled_got);
            pooled_difference.add(&pooled_want, &pooled_got);
            half_pooled_difference.add(&pooled_want, &pooled_half);
            // The whole half-resolution picture, which no run draws, for its own difference.
            half.render_into(pose, &condition, &mut out_half);
            half_difference.add(img.as_raw(), &out_half);
            sparse_passes.push(sparse.render_timed(pose, &condition, &mut out_sparse));
            half_passes.push(half.render_pooled_timed(pose, &condition, shape.downsample, &mut pooled_half));
            reference_ms.push(r);
            fast_ms.push(f);
            sparse_ms.push(f_sparse);
            half_ms.push(f_half);
        }
        let median_passes = |passes: &mut Vec<PassTimes>| {
            let mut median = PassTimes::default();
            for field in PassTimes::PASSES {
                *field(&mut median) = Spread::of(passes.iter_mut().map(|p| *field(p)).collect()).median_ms;
            }
            median.ground_exact_share = passes.iter().map(|p| p.ground_exact_share).sum::<f64>() / passes.len().max(1) as f64;
            median
        };
        let (reference, fast, interpolated, half_spread) =
            (Spread::of(reference_ms), Spread::of(fast_ms), Spread::of(sparse_ms), Spread::of(half_ms));
        rows.push(BenchRow {
            conditions: kind.map_or("reference", Family::name).to_string(),
            views: opts.views.max(1),
            reference,
            fast,
            speedup: reference.median_ms / fast.median_ms,
            differing_views: differing,
            passes: median_passes(&mut passes),
            interpolated,
            interpolated_speedup: reference.median_ms / interpolated.median_ms,
            interpolated_passes: median_passes(&mut sparse_passes),
            interpolated_difference: difference.of(),
            interpolated_pooled_difference: pooled_difference.of(),
            half: half_spread,
            half_speedup: reference.median_ms / half_spread.median_ms,
            half_passes: median_passes(&mut half_passes),
            half_difference: half_difference.of(),
            half_pooled_difference: half_pooled_difference.of(),
        });
    }
    Ok(BenchReport { map: map.source.clone(), width: w, height: h, pool: shape.downsample, lanes: super::fast::lanes_name(), rows })
}

impl BenchReport {
    /// One table of a renderer whose pictures differ from the reference's: its times, speed-up,
    /// differences (pictures and pooled) and exact ground share, per row.
    fn approximation(
        &self,
        f: &mut std::fmt::Formatter<'_>,
        title: &str,
        name: &str,
        of: impl Fn(&BenchRow) -> (&Spread, f64, &Difference, &Difference, &PassTimes),
    ) -> std::fmt::Result {
        let spread = |s: &Spread| format!("{:.2} [{:.2} - {:.2}]", s.median_ms, s.p10_ms, s.p90_ms);
        let differences = |d: &Difference| format!("{:.4} {:>7.4}% {:>4}", d.mean_abs, 100.0 * d.over_8, d.max);
        writeln!(f, "{title}")?;
        writeln!(f, "{:<10} {:>6}  {:>24}  {:>7}  {:>24}  {:>24}  {:>6}", "conditions", "views", name, "speedup", "pictures", "pooled", "exact")?;
        for r in &self.rows {
            let (time, speedup, pictures, pooled, passes) = of(r);
            writeln!(
                f,
                "{:<10} {:>6}  {:>24}  {:>6.2}x  {:>24}  {:>24}  {:>5.1}%",
                r.conditions,
                r.views,
                spread(time),
                speedup,
                differences(pictures),
                differences(pooled),
                100.0 * passes.ground_exact_share
            )?;
        }
        Ok(())
    }
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "render benchmark: {} at {}x{}, fast renderer on {} lanes", self.map, self.width, self.height, self.lanes)?;
        writeln!(f, "ms per view, median [10th - 90th percentile]")?;
        writeln!(
            f,
            "{:<10} {:>6}  {:>24}  {:>24}  {:>7}  {:>9}",
            "conditions", "views", "reference", "fast", "speedup", "differing"
        )?;
        let spread = |s: &Spread| format!("{:.2} [{:.2} - {:.2}]", s.median_ms, s.p10_ms, s.p90_ms);
        for r in &self.rows {
            writeln!(
                f,
                "{:<10} {:>6}  {:>24}  {:>24}  {:>6.2}x  {:>9}",
                r.conditions,
                r.views,
                spread(&r.reference),
                spread(&r.fast),
                r.speedup,
                r.differing_views
            )?;
        }
        writeln!(
            f,
            "against the reference: mean |d|, share off by > 8, max, in the pictures and pooled {0}x{0}; exact: share of ground pixels shaded exactly",
            self.pool
        )?;
        self.approximation(f, "fast renderer, ground interpolated under drawn conditions (the reference condition's stays exact)", "interpolated", |r| {
            (&r.interpolated, r.interpolated_speedup, &r.interpolated_difference, &r.interpolated_pooled_difference, &r.interpolated_passes)
        })?;
        self.approximation(f, &format!("fast renderer, drawn conditions shaded at half resolution (ground interpolated), the sensor applied per pixel and only the view pooled {0}x{0} written (timed, and its pooled difference); pictures: the whole picture it would give", self.pool), "half resolution", |r| {
            (&r.half, r.half_speedup, &r.half_difference, &r.half_pooled_difference, &r.half_passes)
        })?;
        writeln!(f, "by pass, median ms per view (exact / interpolated / half resolution); ceiling: reference / all passes of the exact renderer but the ground")?;
        writeln!(
            f,
            "{:<10} {:>18} {:>18} {:>18} {:>18} {:>18} {:>18}  {:>7}",
            "conditions", "setup", "columns", "sky", "ground", "objects", "sensor", "ceiling"
        )?;
        for r in &self.rows {
            let (mut p, mut q, mut h) = (r.passes, r.interpolated_passes, r.half_passes);
            write!(f, "{:<10}", r.conditions)?;
            for field in PassTimes::PASSES {
                write!(f, " {:>18}", format!("{:.2} / {:.2} / {:.2}", field(&mut p), field(&mut q), field(&mut h)))?;
            }
            writeln!(f, "  {:>6.2}x", r.ceiling_without_ground())?;
        }
        Ok(())
    }
}
