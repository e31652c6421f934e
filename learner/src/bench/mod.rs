//! `learner bench [WHAT…]`: every comparison measured side by side in one run, reported as
//! ratios with medians and spread over repeated trials, printed as a table and written to
//! `bench.json`. Benchmarks, not tests: these machines are shared and noisy, so nothing here
//! fails a build; the table says which targets the measurement met.

pub mod compute;
pub mod system;
pub mod transport;

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use serde::Serialize;
use serde_json::{json, Value};

use crate::cli::BenchArgs;

/// Median and spread of repeated measurements (seconds, or whatever was measured).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Stats {
    pub median: f64,
    pub p10: f64,
    pub p90: f64,
    pub min: f64,
    pub n: usize,
}

pub fn stats(xs: &[f64]) -> Stats {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return Stats { median: f64::NAN, p10: f64::NAN, p90: f64::NAN, min: f64::NAN, n: 0 };
    }
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    Stats { median: q(0.5), p10: q(0.1), p90: q(0.9), min: v[0], n: v.len() }
}

/// Rounds of the scaling measurement (each: 1 actor, then 2).
const SCALING_ROUNDS: usize = 3;

/// One line of the printed table.
struct Row {
    metric: String,
    measured: String,
    target: String,
    met: Option<bool>,
}

struct Report {
    rows: Vec<Row>,
    json: serde_json::Map<String, Value>,
    path: PathBuf,
}

impl Report {
    fn row(&mut self, metric: impl Into<String>, measured: impl Into<String>, target: impl Into<String>, met: Option<bool>) {
        let r = Row { metric: metric.into(), measured: measured.into(), target: target.into(), met };
        println!("{:<58} {:>26}  {:<16} {}", r.metric, r.measured, r.target, mark(r.met));
        self.rows.push(r);
    }

    /// Saves what was measured so far (a later item failing keeps the earlier ones).
    fn section(&mut self, name: &str, v: Value) -> Result<()> {
        self.json.insert(name.into(), v);
        let rows: Vec<Value> = self.rows.iter().map(|r| json!({"metric": r.metric, "measured": r.measured, "target": r.target, "met": r.met})).collect();
        let mut all = self.json.clone();
        all.insert("table".into(), Value::Array(rows));
        navrl::fsutil::write_atomic(&self.path, &serde_json::to_vec_pretty(&Value::Object(all))?).with_context(|| format!("writing {}", self.path.display()))
    }
}

fn mark(met: Option<bool>) -> &'static str {
    match met {
        Some(true) => "met",
        Some(false) => "NOT met",
        None => "",
    }
}

fn ms(s: &Stats) -> String {
    format!("{:.3} ms [{:.3}–{:.3}]", s.median * 1e3, s.p10 * 1e3, s.p90 * 1e3)
}

fn us(s: &Stats) -> String {
    format!("{:.1} µs [{:.1}–{:.1}]", s.median * 1e6, s.p10 * 1e6, s.p90 * 1e6)
}

pub fn run(args: &BenchArgs) -> Result<()> {
    let cfg = args.config.resolve()?;
    let out = args.out.clone().unwrap_or_else(|| Path::new(&cfg.run.out_root).join("bench"));
    let all = args.what.iter().any(|w| w == "all");
    let want = |w: &str| args.what.iter().any(|x| x == w) || (all && w != "protocol");
    if let Some(other) = &args.against {
        anyhow::ensure!(want("protocol") && args.pairs > 0, "--against {}: it compares the protocol's pairs; give `protocol --pairs N` with it", other.display());
        anyhow::ensure!(other.is_file(), "--against {}: no such file (expected a learner binary, e.g. target/release/learner of another checkout)", other.display());
    }
    if let Some(n) = args.actors {
        anyhow::ensure!(args.against.is_some(), "--actors {n}: it sets the mode of the --against pairs; give `protocol --pairs N --against BIN` with it");
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut rep = Report { rows: Vec::new(), json: serde_json::Map::new(), path: out.join("bench.json") };
    rep.json.insert("machine".into(), json!({"cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1), "commit": crate::commands::report::commit()}));
    println!("{:<58} {:>26}  {:<16}", "measurement (median [p10–p90])", "measured", "target");
    let trials = args.trials as usize;

    if want("transport") {
        let t = transport::run(trials, &out)?;
        let (mb, pic_mb) = (t.payload_bytes as f64 / 1e6, t.picture_bytes as f64 / 1e6);
        rep.row(format!("trajectory of pooled views, {mb:.2} MB: iceoryx2 loan+write+send+receive+read, every view in full"), ms(&t.iox.whole), "", None);
        rep.row("  one memcpy of the same bytes", ms(&t.memcpy), "", None);
        let same_ratio = t.iox.whole.median / t.memcpy.median;
        rep.row("  ratio whole / memcpy of the same bytes", format!("{same_ratio:.2}x"), "", None);
        rep.row(format!("  one memcpy of the trajectory's pictures ({pic_mb:.1} MB, what the actor renders)"), ms(&t.memcpy_pictures), "", None);
        let whole_ratio = t.iox.whole.median / t.memcpy_pictures.median;
        rep.row("  ratio whole / memcpy of the pictures (views that never repeat)", format!("{whole_ratio:.2}x"), "<= 2x", Some(whole_ratio <= 2.0));
        rep.row("  of which loan + write the views in place", ms(&t.iox.fill), "", None);
        rep.row("  of which transport (send -> receiver holds it)", us(&t.iox.transport), "", None);
        rep.row("  of which the receiver finding every view by its bytes", ms(&t.iox.read), "", None);
        rep.row("the same trajectory, views the learner holds sent as hashes", ms(&t.held.whole), "", None);
        let held_ratio = t.held.whole.median / t.memcpy_pictures.median;
        rep.row("  ratio whole / memcpy of the pictures (Town 02: views repeat)", format!("{held_ratio:.3}x"), "<= 1.5x", Some(held_ratio <= 1.5));
        rep.row("  of which loan + write hashes and records", us(&t.held.fill), "", None);
        rep.row("  of which transport", us(&t.held.transport), "", None);
        rep.row("  of which the receiver finding every view by its hash", us(&t.held.read), "", None);
        let tr = t.uds_transport.median / t.iox.transport.median;
        rep.row("  Unix socket transport (first write -> last byte read)", ms(&t.uds_transport), "", None);
        // No target: at a pooled trajectory's size both are dominated by the receiver's wake-up.
        rep.row("  ratio socket / iceoryx2 transport", format!("{tr:.1}x"), "", None);
        rep.row("  Unix socket whole (write+transfer+read)", ms(&t.uds_whole), "", None);
        rep.row("64-byte round trip: iceoryx2 (polling)", us(&t.iox_rtt_64), "", None);
        rep.row("64-byte round trip: Unix socket", us(&t.uds_rtt_64), "", None);
        rep.section(
            "transport",
            json!({"payload_bytes": t.payload_bytes, "picture_bytes": t.picture_bytes, "memcpy_pictures_s": t.memcpy_pictures, "ratio_whole_over_memcpy_same_bytes": same_ratio, "iceoryx2_whole_s": t.iox.whole, "iceoryx2_transport_s": t.iox.transport, "iceoryx2_fill_s": t.iox.fill, "iceoryx2_read_s": t.iox.read,
                   "held_whole_s": t.held.whole, "held_transport_s": t.held.transport, "held_fill_s": t.held.fill, "held_read_s": t.held.read, "ratio_held_whole_over_memcpy_pictures": held_ratio, "uds_transport_s": t.uds_transport,
                   "uds_whole_s": t.uds_whole, "memcpy_s": t.memcpy, "rtt64_iceoryx2_s": t.iox_rtt_64, "rtt64_uds_s": t.uds_rtt_64,
                   "ratio_whole_over_memcpy_pictures": whole_ratio, "ratio_uds_over_iceoryx2_transport": tr}),
        )?;
    }

    if want("render") {
        // Views per row: one per trial and at least one round of the map's nodes.
        let world = cfg.world();
        let opts = navrl::render::bench::BenchOptions { map: world.env.map.clone(), views: trials.max(32), settings: navrl::env::views::render_settings(&world), pool: cfg.model.downsample };
        let r = navrl::render::bench::run(&opts).with_context(|| format!("bench render on {}", opts.map))?;
        let mut rows = Vec::new();
        for row in &r.rows {
            let spread = |s: &navrl::render::bench::Spread| format!("{:.2} ms [{:.2}–{:.2}]", s.median_ms, s.p10_ms, s.p90_ms);
            rep.row(format!("render {}x{}, {} ({} views): reference renderer", r.width, r.height, row.conditions, row.views), spread(&row.reference), "", None);
            rep.row(format!("  fast renderer ({} lanes), views differing: {}", r.lanes, row.differing_views), spread(&row.fast), "0 differing", Some(row.differing_views == 0));
            rep.row("  speed-up of the fast renderer, exact ground", format!("{:.2}x", row.speedup), "", None);
            // The target is for drawn conditions, where the world's renderer interpolates its
            // ground (`render.ground`) and may shade at half resolution (`render.resolution`);
            // the reference condition's row is shown beside them.
            let drawn = row.conditions != "reference";
            let differences = |d: &navrl::render::bench::Difference| format!("{:.3} grey levels, {:.3}%, {}", d.mean_abs, 100.0 * d.over_8, d.max);
            let d = &row.interpolated_difference;
            rep.row(
                format!("  fast renderer, ground interpolated ({:.1}% of its pixels exact)", 100.0 * row.interpolated_passes.ground_exact_share),
                spread(&row.interpolated),
                "",
                None,
            );
            rep.row("  speed-up of the fast renderer, ground interpolated", format!("{:.2}x", row.interpolated_speedup), "", None);
            rep.row(
                "  its pictures against the reference's: mean |difference|, share off by > 8, largest",
                differences(d),
                if drawn { "< 1 grey level" } else { "0" },
                Some(if drawn { d.mean_abs < 1.0 } else { d.max == 0 }),
            );
            rep.row(format!("  the same pooled {0}x{0}", r.pool), differences(&row.interpolated_pooled_difference), "", None);
            rep.row(format!("  fast renderer, half resolution (ground interpolated), only the view pooled {0}x{0} written", r.pool), spread(&row.half), "", None);
            let (target, met) = if drawn { (">= 7x", Some(row.half_speedup >= 7.0)) } else { ("", None) };
            rep.row("  speed-up of the fast renderer, half resolution", format!("{:.2}x", row.half_speedup), target, met);
            let hp = &row.half_pooled_difference;
            rep.row(
                format!("  its pooled {0}x{0} bytes against the reference's pooled (what the network sees)", r.pool),
                differences(hp),
                if drawn { "< 1 grey level" } else { "0" },
                Some(if drawn { hp.mean_abs < 1.0 } else { hp.max == 0 }),
            );
            rep.row("  the whole picture it would give, against the reference's", differences(&row.half_difference), "", None);
            let p = &row.passes;
            rep.row(
                "  fast by pass: setup / columns / sky / ground / objects / sensor",
                format!("{:.2} / {:.2} / {:.2} / {:.2} / {:.2} / {:.2} ms", p.setup_ms, p.columns_ms, p.sky_ms, p.ground_ms, p.objects_ms, p.sensor_ms),
                "",
                None,
            );
            rep.row("  speed-up if the ground cost nothing", format!("{:.2}x", row.ceiling_without_ground()), "", None);
            rows.push(json!({"conditions": row.conditions, "views": row.views, "reference_ms": {"median": row.reference.median_ms, "p10": row.reference.p10_ms, "p90": row.reference.p90_ms},
                             "fast_ms": {"median": row.fast.median_ms, "p10": row.fast.p10_ms, "p90": row.fast.p90_ms}, "speedup": row.speedup, "differing_views": row.differing_views,
                             "fast_passes_ms": {"setup": p.setup_ms, "columns": p.columns_ms, "sky": p.sky_ms, "ground": p.ground_ms, "objects": p.objects_ms, "sensor": p.sensor_ms},
                             "speedup_ceiling_without_ground": row.ceiling_without_ground(),
                             "interpolated_ms": {"median": row.interpolated.median_ms, "p10": row.interpolated.p10_ms, "p90": row.interpolated.p90_ms},
                             "interpolated_speedup": row.interpolated_speedup, "interpolated_ground_ms": row.interpolated_passes.ground_ms,
                             "interpolated_ground_exact_share": row.interpolated_passes.ground_exact_share,
                             "interpolated_mean_abs_difference": d.mean_abs, "interpolated_share_over_8": d.over_8, "interpolated_max_difference": d.max,
                             "interpolated_pooled_mean_abs_difference": row.interpolated_pooled_difference.mean_abs, "interpolated_pooled_share_over_8": row.interpolated_pooled_difference.over_8,
                             "half_ms": {"median": row.half.median_ms, "p10": row.half.p10_ms, "p90": row.half.p90_ms}, "half_speedup": row.half_speedup,
                             "half_passes_ms": {"setup": row.half_passes.setup_ms, "columns": row.half_passes.columns_ms, "sky": row.half_passes.sky_ms, "ground": row.half_passes.ground_ms, "objects": row.half_passes.objects_ms, "sensor": row.half_passes.sensor_ms},
                             "half_mean_abs_difference": row.half_difference.mean_abs, "half_share_over_8": row.half_difference.over_8, "half_max_difference": row.half_difference.max,
                             "half_pooled_mean_abs_difference": hp.mean_abs, "half_pooled_share_over_8": hp.over_8, "half_pooled_max_difference": hp.max}));
        }
        rep.section("render", json!({"map": r.map, "width": r.width, "height": r.height, "lanes": r.lanes, "rows": rows}))?;
    }

    if want("compute") {
        let cores = std::thread::available_parallelism().map(|n| n.get() as i32).unwrap_or(1);
        let threads: Vec<i32> = if cores >= 2 { vec![1, 2] } else { vec![1] };
        let c = compute::run(&cfg, trials, &threads)?;
        rep.row("replay batch: rows / distinct views", format!("{:.0} / {:.0}", c.rows, c.distinct_views), "", None);
        let mut per = Vec::new();
        for ((th, d), (_, p)) in c.dedup.iter().zip(&c.plain) {
            let ratio = p.median / d.median;
            rep.row(format!("replay update, {th} thread(s): distinct views"), ms(d), "", None);
            rep.row(format!("replay update, {th} thread(s): every sample encoded"), ms(p), "", None);
            // The target is for batches whose views repeat (fewer distinct views than rows).
            let repeats = c.distinct_views < c.rows;
            let (target, met) = if repeats { (">= 3x", Some(ratio >= 3.0)) } else { ("(views do not repeat)", None) };
            rep.row(format!("  speed-up of the deduplicated path, {th} thread(s)"), format!("{ratio:.1}x"), target, met);
            let mm = compute::at_threads(&c.matmul, *th);
            let achieved = c.update_flops / d.median;
            rep.row(format!("  update {:.2} GFLOP/s vs matmul {:.1} GFLOP/s, {th} thread(s)", achieved / 1e9, mm / 1e9), format!("{:.2}", achieved / mm), ">= 0.5", Some(achieved / mm >= 0.5));
            // What libtorch's own convolution kernels reach at these shapes: a ceiling for the update.
            let conv = compute::at_threads(&c.conv_stack, *th);
            rep.row(format!("  conv stack alone (one encoder, fwd + bwd) {:.2} GFLOP/s vs matmul, {th} thread(s)", conv / 1e9), format!("{:.2}", conv / mm), "(ceiling)", None);
            let layers = c.conv_layers.iter().find(|l| l.0 == *th).map(|l| l.1.clone()).unwrap_or_default();
            let shapes = navrl::model::flops::conv_layers(&cfg.model, cfg.env.image_height, cfg.env.image_width);
            for (i, (rate, l)) in layers.iter().zip(&shapes).enumerate() {
                let (cin, cout, k, s) = (l.in_channels, l.out_channels, l.kernel, l.stride);
                rep.row(format!("    conv layer {} alone ({cin}->{cout}, {k}x{k} stride {s}) {:.2} GFLOP/s vs matmul", i + 1, rate / 1e9), format!("{:.2}", rate / mm), "", None);
            }
            // The bound today's kernels set: the update's convolutions alone, at its own shapes,
            // and every other FLOP at the matmul's rate.
            let convs_s = compute::at_threads(&c.update_convs, *th);
            let bound = c.update_flops / (convs_s + (c.update_flops - c.update_conv_flops) / mm) / mm;
            rep.row(
                format!("  the update's convolutions alone {:.2} ms of {:.2} ms; bound, the rest at matmul speed, {th} thread(s)", convs_s * 1e3, d.median * 1e3),
                format!("{bound:.2}"),
                "(ceiling)",
                None,
            );
            per.push(json!({"threads": th, "dedup_update_s": d, "update_convs_s": convs_s, "efficiency_bound": bound, "plain_update_s": p, "speedup": ratio, "updates_per_second": 1.0 / d.median,
                            "update_flops_per_s": achieved, "matmul_flops_per_s": mm, "efficiency": achieved / mm,
                            "conv_stack_flops_per_s": conv, "conv_stack_efficiency": conv / mm,
                            "conv_layer_efficiency": layers.iter().map(|r| r / mm).collect::<Vec<f64>>()}));
        }
        if let (Some(a), Some(b)) = (c.dedup.first(), c.dedup.get(1)) {
            let scaling = a.1.median / b.1.median;
            rep.row(format!("learner updates/s alone, 1 -> 2 threads: {:.1} -> {:.1}", 1.0 / a.1.median, 1.0 / b.1.median), format!("{scaling:.2}x"), ">= 1.8x", Some(scaling >= 1.8));
        }
        rep.section("compute", json!({"rows": c.rows, "distinct_views": c.distinct_views, "update_flops": c.update_flops, "per_threads": per}))?;
    }

    if want("scaling") {
        let warm = Duration::from_secs(3);
        let window = Duration::from_secs(args.window);
        // Alternating rounds, so that a slow phase of a shared machine hits both counts.
        let (mut ones, mut twos) = (Vec::new(), Vec::new());
        for _ in 0..SCALING_ROUNDS {
            ones.push(system::actor_steps_per_second(&cfg, &out, 1, warm, window)?);
            twos.push(system::actor_steps_per_second(&cfg, &out, 2, warm, window)?);
        }
        let of = |rates: &[system::ActingRate], f: fn(&system::ActingRate) -> f64| rates.iter().map(f).collect::<Vec<f64>>();
        let wall_ratios: Vec<f64> = ones.iter().zip(&twos).map(|(a, b)| b.steps_per_second / a.steps_per_second).collect();
        // What two actors would do with a core each: twice the ratio of their steps per CPU-second
        // to one actor's. The wall-clock ratio is this, capped by the cores the drain leaves.
        let core_ratios: Vec<f64> = ones.iter().zip(&twos).map(|(a, b)| 2.0 * b.steps_per_actor_cpu_second / a.steps_per_actor_cpu_second).collect();
        let ceilings: Vec<f64> = ones.iter().zip(&twos).map(|(a, b)| b.actor_cores / a.actor_cores).collect();
        let (one, two) = (stats(&of(&ones, |r| r.steps_per_second)), stats(&of(&twos, |r| r.steps_per_second)));
        let (wall, per_core, ceiling) = (stats(&wall_ratios), stats(&core_ratios), stats(&ceilings));
        let spread = |s: &Stats| format!("{:.0} [{:.0}–{:.0}]", s.median, s.p10, s.p90);
        let cores = |rates: &[system::ActingRate]| {
            let (a, d) = (stats(&of(rates, |r| r.actor_cores)), stats(&of(rates, |r| r.drain_cores)));
            format!("{:.2} / {:.2}", a.median, d.median)
        };
        rep.row("environment steps/s, 1 actor process (learner draining)", spread(&one), "", None);
        rep.row("environment steps/s, 2 actor processes", spread(&two), "", None);
        // Where the cores go: on a 2-core machine the draining learner's share is what two
        // actors cannot have.
        rep.row("  cores busy, actors / draining learner: 1 actor", cores(&ones), "", None);
        rep.row("  cores busy, actors / draining learner: 2 actors", cores(&twos), "", None);
        let ratio = |s: &Stats| format!("{:.2}x [{:.2}–{:.2}]", s.median, s.p10, s.p90);
        rep.row(format!("  wall-clock ratio 2 / 1 actors, median of {SCALING_ROUNDS} rounds"), ratio(&wall), "", None);
        rep.row("  … its ceiling on this machine: the actors' cores, 2 / 1 actors", ratio(&ceiling), "", None);
        rep.row("  the actors' own scaling: 2 x their steps per CPU-second, 2 / 1 actors", ratio(&per_core), ">= 1.8x", Some(per_core.median >= 1.8));
        rep.section(
            "scaling",
            json!({"rounds_1_actor": ones, "rounds_2_actors": twos, "wall_ratios": wall_ratios, "wall_ratio_median": wall.median,
                   "core_ceilings": ceilings, "per_core_ratios": core_ratios, "per_core_ratio_median": per_core.median, "window_s": args.window}),
        )?;
    }

    let cfg_args = args.config.to_flags();
    if want("system") {
        let mut runs = Vec::new();
        for actors in [None, Some(1), Some(2)] {
            let r = system::timed_run(&cfg_args, &out, "system", actors, args.episodes, actors == Some(2))?;
            rep.row(
                format!("{} episodes, {}: wall / test success / lag", args.episodes, r.mode),
                format!("{:.1} s / {:.0}% / {:.2}", r.wall_seconds, r.test_success_rate * 100.0, r.policy_lag_mean),
                "",
                None,
            );
            rep.row(format!("  {}: replay memory / learner peak RSS", r.mode), format!("{:.0} MB / {:.0} MB", r.replay_memory_mb, r.peak_rss_mb), "", None);
            runs.push(r);
        }
        for r in &runs[1..] {
            pickup_rows(&mut rep, r);
        }
        let speed = runs[0].wall_seconds / runs[2].wall_seconds;
        rep.row("  speed-up of 2 actors over the local mode", format!("{speed:.2}x"), "> 1x", Some(speed > 1.0));
        print_profile(&runs[2]);
        rep.section("system", json!({"runs": runs, "speedup_2_actors_over_local": speed, "trace_dir": out.join("trace")}))?;
    }

    if want("remote") {
        // The bridge's own benchmark: the same actors through local iceoryx2 and through both
        // bridges over Zenoh TCP on loopback; its table is printed as it runs.
        let bin = std::env::current_exe().context("locating the learner binary")?.with_file_name("navrl-bridge");
        let json_path = out.join("remote.json");
        let mut c = std::process::Command::new(&bin);
        c.arg("bench").arg("--seconds").arg(args.window.to_string()).arg("--out").arg(&json_path);
        c.args(args.config.to_flags());
        let status = c.status().with_context(|| format!("starting {} (build it with `cargo build --release --bins`)", bin.display()))?;
        anyhow::ensure!(status.success(), "navrl-bridge bench failed ({status})");
        let v = crate::json::read_json(&json_path)?;
        rep.row("actors across a Zenoh link: see the table above", json_path.display().to_string(), "", None);
        rep.section("remote", v)?;
    }

    // With --pairs, only the pairs: a lone distributed run would add nothing they do not show.
    if want("protocol") && args.pairs == 0 {
        let r = system::timed_run(&cfg_args, &out, "protocol", Some(2), cfg.protocol.train_episodes, false)?;
        rep.row(
            format!("paper protocol ({} episodes), 2 actors: wall", cfg.protocol.train_episodes),
            format!("{:.0} s", r.wall_seconds),
            "< 180 s",
            Some(r.wall_seconds < 180.0),
        );
        rep.row("  test success / mean lag", format!("{:.0}% / {:.2}", r.test_success_rate * 100.0, r.policy_lag_mean), "", None);
        rep.row("  replay memory / learner peak RSS", format!("{:.0} MB / {:.0} MB", r.replay_memory_mb, r.peak_rss_mb), "a few GB", Some(r.peak_rss_mb < 4096.0));
        pickup_rows(&mut rep, &r);
        print_profile(&r);
        rep.section("protocol", json!(r))?;
    }
    if want("protocol") && args.pairs > 0 {
        if let Some(other) = &args.against {
            return against_pairs(args, &cfg_args, &out, &cfg, other, rep);
        }
        let mut pairs = Vec::new();
        let ratios = alternating_pairs(&mut rep, args.pairs, ["single-process", "distributed"], |rep, i, which| {
            let r = system::timed_run(&cfg_args, &out, &format!("pair{}", i + 1), [None, Some(2)][which], cfg.protocol.train_episodes, false)?;
            rep.row(
                format!("  pair {}, {}: wall / test success / lag / peak RSS", i + 1, r.mode),
                format!("{:.0} s / {:.0}% / {:.2} / {:.0} MB", r.wall_seconds, r.test_success_rate * 100.0, r.policy_lag_mean, r.peak_rss_mb),
                "",
                None,
            );
            let wall = r.wall_seconds;
            pairs.push(json!(r));
            Ok(wall)
        })?;
        if !ratios.is_empty() {
            let s = stats(&ratios);
            rep.row("  distributed sooner than single-process, median of the pairs", format!("{:.2}x", s.median), ">= 1.3x where acting costs", Some(s.median >= 1.3));
            rep.section("protocol_pairs", json!({"ratios": ratios, "runs": pairs}))?;
        }
    }
    println!("wrote {}", rep.path.display());
    Ok(())
}

/// `protocol --pairs N --against BIN`: this binary's protocol against another binary's, in
/// alternating order, both single-process or both with `--actors A` actor processes.
fn against_pairs(args: &BenchArgs, cfg_args: &[String], out: &Path, cfg: &navrl::config::Config, other: &Path, mut rep: Report) -> Result<()> {
    let episodes = cfg.protocol.train_episodes;
    let me = std::env::current_exe().context("locating the learner binary")?;
    let mode = args.actors.map_or("single-process".to_string(), |n| format!("distributed, {n} actors"));
    rep.row("  both binaries' mode", mode.clone(), "", None);
    let mut runs = Vec::new();
    let ratios = alternating_pairs(&mut rep, args.pairs, ["the other binary", "this one"], |rep, i, which| {
        let (exe, tag, who) = if which == 0 { (other, format!("pair{}-against", i + 1), "the other binary") } else { (me.as_path(), format!("pair{}", i + 1), "this binary") };
        let r = system::timed_run_of(exe, cfg_args, out, &tag, args.actors, episodes, false)?;
        rep.row(
            format!("  pair {}, {who}: wall / test success (splits) / peak RSS", i + 1),
            format!("{:.0} s / {} / {:.0} MB", r.wall_seconds, split_successes(&r), r.peak_rss_mb),
            "",
            None,
        );
        let wall = r.wall_seconds;
        runs.push(json!(r));
        Ok(wall)
    })?;
    let s = stats(&ratios);
    // The bars of docs/performance.md: twice as soon where every visit renders a picture, not
    // slower on a world of stored pictures.
    let (target, bar) = if cfg.env.appearance == navrl::config::AppearanceMode::PerVisit { (">= 2x (per_visit)", 2.0) } else { (">= 1x (not slower)", 1.0) };
    rep.row("  this binary sooner than the other, median of the pairs", format!("{:.2}x", s.median), target, Some(s.median >= bar));
    rep.section("against_pairs", json!({"against": other, "mode": mode, "actors": args.actors, "ratios": ratios, "runs": runs}))?;
    println!("wrote {}", rep.path.display());
    Ok(())
}

/// Runs `pairs` pairs of two contenders, the first of them first in odd pairs and second in even
/// ones, so that a drift of the machine hits both alike. `run(rep, i, which)` runs contender
/// `which` (0 or 1) of pair `i` and returns its wall seconds; one row per pair gives the ratio of
/// the first's wall time to the second's, and the ratios are returned in pair order.
fn alternating_pairs(rep: &mut Report, pairs: u32, names: [&str; 2], mut run: impl FnMut(&mut Report, u32, usize) -> Result<f64>) -> Result<Vec<f64>> {
    let mut ratios = Vec::new();
    for i in 0..pairs {
        let order = if i % 2 == 0 { [0, 1] } else { [1, 0] };
        let mut wall = [0.0; 2];
        for which in order {
            wall[which] = run(rep, i, which)?;
        }
        let ratio = wall[0] / wall[1];
        rep.row(format!("  pair {} ({} first): {} / {}", i + 1, names[order[0]], names[0], names[1]), format!("{:.0} s / {:.0} s = {ratio:.2}x", wall[0], wall[1]), "", None);
        ratios.push(ratio);
    }
    Ok(ratios)
}

/// Test success on each split a run's `summary.json` reports, in per cent: training's
/// conditions and goals, then unseen conditions and unseen goals where the world holds them out.
fn split_successes(r: &system::SystemRun) -> String {
    let s = crate::json::read_json(&r.run_dir.join("summary.json")).unwrap_or(Value::Null);
    let mut parts = vec![format!("{:.0}%", r.test_success_rate * 100.0)];
    for key in ["test_unseen_conditions", "test_unseen_goals"] {
        if let Some(v) = s[key]["success_rate"].as_f64() {
            parts.push(format!("{:.0}%", v * 100.0));
        }
    }
    parts.join(" · ")
}

/// Weights pick-up against one update, and how the views travelled, for a distributed run.
fn pickup_rows(rep: &mut Report, r: &system::SystemRun) {
    let ratio = r.weights_pickup_ms_median / r.update_ms;
    rep.row(
        format!("  {}: weights pick-up median / p90 (worst actor), one update", r.mode),
        format!("{:.2} / {:.2} ms, {:.1} ms", r.weights_pickup_ms_median, r.weights_pickup_ms_p90, r.update_ms),
        "",
        None,
    );
    rep.row(format!("  {}: pick-up median / one update", r.mode), format!("{ratio:.2}"), "< 1", Some(ratio < 1.0));
    let total = (r.views_sent_full + r.views_sent_as_hash).max(1);
    rep.row(
        format!("  {}: views sent as hashes", r.mode),
        format!("{:.1}% of {}", 100.0 * r.views_sent_as_hash as f64 / total as f64, total),
        "",
        None,
    );
}

fn print_profile(r: &system::SystemRun) {
    println!("  time per stage, {} run ({:.1} s wall):", r.mode, r.wall_seconds);
    for (process, stages) in &r.profile {
        let mut s: Vec<_> = stages.iter().collect();
        s.sort_by(|a, b| b.1 .0.total_cmp(&a.1 .0));
        let line: Vec<String> = s.iter().take(9).map(|(k, (sec, share))| format!("{k} {sec:.1}s ({:.0}%)", share * 100.0)).collect();
        println!("    {process:<8} {}", line.join(", "));
    }
}
