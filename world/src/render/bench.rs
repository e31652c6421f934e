//! Side-by-side timing of the reference renderer and [`FastRenderer`] (`./launch.sh bench
//! render` and `cargo run -p world --release --example bench_render`).
//!
//! Both renderers draw the same views in one run, each view timed on its own and the order
//! alternating from view to view, so drift in the machine's speed (other work on shared cores)
//! falls on both alike. Every pair of pictures is also compared byte for byte. A third,
//! separately timed render of each view splits the fast renderer's time by pass.

use std::time::Instant;

use super::fast::PassTimes;
use super::{Condition, Family, FastRenderer, RenderSettings};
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
    /// The full run: 192 views (six rounds of Town 02's 32 nodes) per row.
    pub fn full() -> BenchOptions {
        BenchOptions { map: "builtin:town02".into(), views: 192, settings: RenderSettings::default() }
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

/// Times both renderers on `opts.views` views per row: the reference condition, then drawn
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
    let (w, h) = fast.size();
    let mut out = vec![0u8; w as usize * h as usize];
    let kinds: Vec<Option<Family>> = std::iter::once(None).chain(Family::ALL.map(Some)).collect();
    let mut rows = Vec::new();
    // One untimed view of each renderer first, so neither pays for warming caches and scratch.
    let warm = Condition::reference();
    let _ = fast.reference().render(&poses[0], &warm);
    fast.render_into(&poses[0], &warm, &mut out);
    for kind in kinds {
        let (mut reference_ms, mut fast_ms, mut differing) = (Vec::new(), Vec::new(), 0);
        let mut passes: Vec<PassTimes> = Vec::new();
        for i in 0..opts.views.max(1) {
            let pose = &poses[i % poses.len()];
            let condition = match kind {
                None => Condition::reference(),
                Some(f) => Condition::draw(0xBE7C_0000 + i as u64, &[f]),
            };
            let time_reference = || {
                let t = Instant::now();
                let img = std::hint::black_box(fast.reference().render(pose, &condition));
                (t.elapsed().as_secs_f64() * 1e3, img)
            };
            let time_fast = |out: &mut [u8]| {
                let t = Instant::now();
                fast.render_into(pose, &condition, out);
                std::hint::black_box(&*out);
                t.elapsed().as_secs_f64() * 1e3
            };
            let (r, f, img) = if i % 2 == 0 {
                let (r, img) = time_reference();
                (r, time_fast(&mut out), img)
            } else {
                let f = time_fast(&mut out);
                let (r, img) = time_reference();
                (r, f, img)
            };
            let untimed_differs = img.as_raw() != &out;
            passes.push(fast.render_timed(pose, &condition, &mut out));
            differing += usize::from(untimed_differs || img.as_raw() != &out);
            reference_ms.push(r);
            fast_ms.push(f);
        }
        let (reference, fast) = (Spread::of(reference_ms), Spread::of(fast_ms));
        let mut median = PassTimes::default();
        for field in PassTimes::PASSES {
            *field(&mut median) = Spread::of(passes.iter_mut().map(|p| *field(p)).collect()).median_ms;
        }
        let passes = median;
        rows.push(BenchRow {
            conditions: kind.map_or("reference", Family::name).to_string(),
            views: opts.views.max(1),
            reference,
            fast,
            speedup: reference.median_ms / fast.median_ms,
            differing_views: differing,
            passes,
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
        writeln!(f, "fast renderer by pass, median ms per view; ceiling: reference / all passes but the ground")?;
        writeln!(
            f,
            "{:<10} {:>6} {:>8} {:>6} {:>7} {:>8} {:>7}  {:>7}",
            "conditions", "setup", "columns", "sky", "ground", "objects", "sensor", "ceiling"
        )?;
        for r in &self.rows {
            let p = &r.passes;
            writeln!(
                f,
                "{:<10} {:>6.2} {:>8.2} {:>6.2} {:>7.2} {:>8.2} {:>7.2}  {:>6.2}x",
                r.conditions,
                p.setup_ms,
                p.columns_ms,
                p.sky_ms,
                p.ground_ms,
                p.objects_ms,
                p.sensor_ms,
                r.ceiling_without_ground()
            )?;
        }
        Ok(())
    }
}
