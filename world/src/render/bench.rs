//! Side-by-side timing of the reference renderer and [`FastRenderer`] (`./launch.sh bench
//! render` and `cargo run -p world --release --example bench_render`).
//!
//! The reference renderer, the fast renderer with its exact ground and the fast renderer with
//! its interpolated ground ([`GroundShading`]) draw the same views in one run, each view timed on
//! its own and the order rotating from view to view, so drift in the machine's speed (other
//! work on shared cores) falls on all three alike. The exact fast pictures are compared with the
//! reference's byte for byte, the interpolated ones measured against them (mean absolute grey
//! level, share of pixels off by more than 8). Separately timed renders of each view split both
//! fast renderers' time by pass.

use std::time::Instant;

use super::fast::PassTimes;
use super::{Condition, Family, FastRenderer, GroundShading, RenderSettings};
use crate::map::{Map, MapError};

/// What to time.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// A map spec (`builtin:town02`, `generate:8x7:seed=1`, a file).
    pub map: String,
    /// Views per condition family (and for the reference condition).
    pub views: usize,
    pub settings: RenderSettings,
}

impl BenchOptions {
    /// The full run: 200 views per row (1000 under drawn conditions), cycling through Town
    /// 02's 32 nodes.
    pub fn full() -> BenchOptions {
        BenchOptions { map: "builtin:town02".into(), views: 200, settings: RenderSettings::default() }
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
    /// Which lane-wise code the fast renderer ran (`avx2` or `sse2`).
    pub lanes: &'static str,
    pub rows: Vec<BenchRow>,
}

/// Reference (0), exact fast (1) and interpolated fast (2), in each of their six orders.
const ORDERS: [[u8; 3]; 6] = [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]];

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
    let (w, h) = fast.size();
    let mut out = vec![0u8; w as usize * h as usize];
    let mut out_sparse = out.clone();
    let kinds: Vec<Option<Family>> = std::iter::once(None).chain(Family::ALL.map(Some)).collect();
    let mut rows = Vec::new();
    // One untimed view of each renderer first, so none pays for warming caches and scratch.
    let warm = Condition::reference();
    let _ = fast.reference().render(&poses[0], &warm);
    fast.render_into(&poses[0], &warm, &mut out);
    sparse.render_into(&poses[0], &Condition::draw(1, &[Family::Clear]), &mut out_sparse);
    for kind in kinds {
        let (mut reference_ms, mut fast_ms, mut sparse_ms, mut differing) = (Vec::new(), Vec::new(), Vec::new(), 0);
        let (mut passes, mut sparse_passes): (Vec<PassTimes>, Vec<PassTimes>) = (Vec::new(), Vec::new());
        let mut difference = DifferenceSum::default();
        for i in 0..opts.views.max(1) {
            let pose = &poses[i % poses.len()];
            let condition = match kind {
                None => Condition::reference(),
                Some(f) => Condition::draw(0xBE7C_0000 + i as u64, &[f]),
            };
            let (mut r, mut f, mut f_sparse, mut img) = (0.0, 0.0, 0.0, None);
            // The six orders of the three renderers, one after the other.
            for who in ORDERS[i % ORDERS.len()] {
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
                    _ => {
                        sparse.render_into(pose, &condition, &mut out_sparse);
                        std::hint::black_box(&out_sparse);
                        f_sparse = t.elapsed().as_secs_f64() * 1e3;
                    }
                }
            }
            let img = img.expect("every order runs the reference");
            let untimed_differs = img.as_raw() != &out;
            passes.push(fast.render_timed(pose, &condition, &mut out));
            differing += usize::from(untimed_differs || img.as_raw() != &out);
            difference.add(img.as_raw(), &out_sparse);
            sparse_passes.push(sparse.render_timed(pose, &condition, &mut out_sparse));
            reference_ms.push(r);
            fast_ms.push(f);
            sparse_ms.push(f_sparse);
        }
        let median_passes = |passes: &mut Vec<PassTimes>| {
            let mut median = PassTimes::default();
            for field in PassTimes::PASSES {
                *field(&mut median) = Spread::of(passes.iter_mut().map(|p| *field(p)).collect()).median_ms;
            }
            median.ground_exact_share = passes.iter().map(|p| p.ground_exact_share).sum::<f64>() / passes.len().max(1) as f64;
            median
        };
        let (reference, fast, interpolated) = (Spread::of(reference_ms), Spread::of(fast_ms), Spread::of(sparse_ms));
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
        });
    }
    Ok(BenchReport { map: map.source.clone(), width: w, height: h, lanes: super::fast::lanes_name(), rows })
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
        writeln!(f, "fast renderer, ground interpolated under drawn conditions (the reference condition's stays exact); exact: share of ground pixels shaded exactly")?;
        writeln!(
            f,
            "{:<10} {:>6}  {:>24}  {:>7}  {:>10}  {:>8}  {:>4}  {:>6}",
            "conditions", "views", "interpolated", "speedup", "mean |d|", "> 8", "max", "exact"
        )?;
        for r in &self.rows {
            let d = &r.interpolated_difference;
            writeln!(
                f,
                "{:<10} {:>6}  {:>24}  {:>6.2}x  {:>10.4}  {:>7.4}%  {:>4}  {:>5.1}%",
                r.conditions,
                r.views,
                spread(&r.interpolated),
                r.interpolated_speedup,
                d.mean_abs,
                100.0 * d.over_8,
                d.max,
                100.0 * r.interpolated_passes.ground_exact_share
            )?;
        }
        writeln!(f, "by pass, median ms per view (exact / interpolated); ceiling: reference / all passes but the ground")?;
        writeln!(
            f,
            "{:<10} {:>11} {:>11} {:>11} {:>11} {:>11} {:>11}  {:>7}",
            "conditions", "setup", "columns", "sky", "ground", "objects", "sensor", "ceiling"
        )?;
        for r in &self.rows {
            let (mut p, mut q) = (r.passes, r.interpolated_passes);
            write!(f, "{:<10}", r.conditions)?;
            for field in PassTimes::PASSES {
                write!(f, " {:>11}", format!("{:.2} / {:.2}", field(&mut p), field(&mut q)))?;
            }
            writeln!(f, "  {:>6.2}x", r.ceiling_without_ground())?;
        }
        Ok(())
    }
}
