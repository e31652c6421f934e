//! `report DIR` (and the end of `sweep`): reads the run folders of a sweep (`DIR/runs/*`) or one run folder, and writes
//! into DIR `TABLE.md`, `table.csv`, `figures/*.{png,svg}` and `REPORT.md`. Runs on several
//! maps get a section (and figure names) per map.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plotters::prelude::{RGBColor, SeriesLabelPosition};

use navrl::config::{Exploration, Fusion};
use navrl::env::World;
use navrl::eval::evaluate;

use crate::cli::ReportArgs;
use crate::report::figures::{self, Chart, Series};
use crate::report::findings::findings;
use crate::report::routes::{encode_png, pick, RoutePainter};
use crate::report::runs::{discover, map_label, EvalRow, Memory, Run, Setting};
use crate::report::stats::{mean_curve, CurvePoint};
use crate::report::table::{column_title, columns, fmt_seconds, fusion_title, Column, Table};
use crate::trained::{test_settings, TrainedAgent};

/// Routes drawn per map in the report.
const ROUTES: usize = 4;

/// Files to write, relative to the report folder, built in memory first.
type Files = Vec<(PathBuf, Vec<u8>)>;

/// The runs of one map.
struct Group<'a> {
    map: String,
    /// Appended to figure names when there are several maps.
    suffix: String,
    runs: Vec<&'a Run>,
}

/// What [`write`] wrote.
#[derive(Clone, Copy, Debug)]
pub struct Written {
    /// Run folders found.
    pub runs: usize,
    /// Of those, runs with a summary.json.
    pub finished: usize,
    /// Files written under `figures/`.
    pub figures: usize,
}

pub fn run(args: &ReportArgs) -> Result<()> {
    let dir = &args.dir;
    let w = write(dir)?;
    println!(
        "report of {} run{} ({} finished): TABLE.md, table.csv, REPORT.md and {} figure files ({}) in {}",
        w.runs,
        if w.runs == 1 { "" } else { "s" },
        w.finished,
        w.figures,
        dir.join("figures").display(),
        dir.display()
    );
    Ok(())
}

/// Builds the report of the sweep folder or run folder `dir` and writes it into `dir`: what
/// `report DIR` does, and how a sweep ends.
pub fn write(dir: &Path) -> Result<Written> {
    let runs = discover(dir)?;
    let mut by_map: BTreeMap<String, Vec<&Run>> = BTreeMap::new();
    for r in &runs {
        by_map.entry(r.config.env.map.clone()).or_default().push(r);
    }
    let several = by_map.len() > 1;
    let groups: Vec<Group> = by_map
        .into_iter()
        .map(|(map, runs)| Group { suffix: if several { format!("-{}", map_label(&map)) } else { String::new() }, map, runs })
        .collect();

    let mut files: Files = Vec::new();
    let mut table_md = String::new();
    let mut csv = String::new();
    let mut report = String::new();
    // One set of columns for every map, so that the maps' tables (and table.csv's rows) line up.
    let columns = columns(&runs.iter().collect::<Vec<&Run>>());
    let finished = runs.iter().filter(|r| r.summary.is_some()).count();
    let _ = writeln!(report, "# Report: {}\n", dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into_owned()));
    let _ = writeln!(
        report,
        "Built from {} run folder{} ({finished} finished) in `{}`; commit `{}`; `./launch.sh report {}` rebuilds it. \
         Cells average the finished runs of a setting over their seeds (sample std); the paper's figure is one run.\n",
        runs.len(),
        if runs.len() == 1 { "" } else { "s" },
        dir.display(),
        commit(),
        dir.display()
    );
    for g in &groups {
        let table = Table::build_with(&g.runs, columns.clone());
        let heading = if several { format!("## Map `{}`\n\n", g.map) } else { String::new() };
        let _ = write!(table_md, "{heading}{}", table.markdown());
        let table_csv = table.csv(&g.map);
        csv.push_str(if csv.is_empty() { &table_csv } else { table_csv.split_once('\n').map_or("", |x| x.1) });
        let h = if several { "###" } else { "##" };
        report.push_str(&heading);
        let _ = writeln!(report, "{h} Table I\n\n{}", table.markdown());
        let _ = writeln!(report, "{h} What agrees with the paper and what does not\n");
        for f in findings(&table) {
            let _ = writeln!(report, "- {f}");
        }
        report.push('\n');
        report.push_str(&curve_figures(g, &table, h, &mut files)?);
        report.push_str(&split_figures(g, h, &mut files)?);
        // Routes need the map again; a map that moved since training costs the routes, not the report.
        match route_figures(g, h, &mut files) {
            Ok(md) => report.push_str(&md),
            Err(e) => {
                tracing::warn!("no route pictures: {e:#}");
                let _ = writeln!(report, "{h} Routes\n\nNot drawn: {e:#}.\n");
            }
        }
        report.push_str(&memory_figure(g, h, &mut files)?);
        report.push_str(&runs_table(g, h));
    }
    let (config_name, config_text) = config_listing(dir, &runs)?;
    let _ = writeln!(report, "## Configuration\n\n`{config_name}`:\n\n```toml\n{}\n```", config_text.trim_end());
    if let Ok(grid) = std::fs::read_to_string(dir.join("grid.toml")) {
        let _ = writeln!(report, "\nThe sweep's grid (`grid.toml`):\n\n```toml\n{}\n```", grid.trim_end());
    }
    files.push(("TABLE.md".into(), format!("# Table I\n\n{table_md}").into_bytes()));
    files.push(("table.csv".into(), csv.into_bytes()));
    files.push(("REPORT.md".into(), report.into_bytes()));
    for (rel, bytes) in &files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        navrl::fsutil::write_atomic(&path, bytes)?;
    }
    let figures = files.iter().filter(|(p, _)| p.starts_with("figures")).count();
    Ok(Written { runs: runs.len(), finished, figures })
}

fn exploration_color(e: Exploration) -> RGBColor {
    match e {
        Exploration::EpsilonGreedy => RGBColor(31, 119, 180),
        Exploration::Categorical => RGBColor(255, 127, 14),
        Exploration::EpsilonCategorical => RGBColor(44, 160, 44),
        Exploration::Adaptive => RGBColor(148, 103, 189),
    }
}

fn fusion_color(f: Fusion) -> RGBColor {
    match f {
        Fusion::Concat => RGBColor(31, 119, 180),
        Fusion::Hadamard => RGBColor(214, 39, 40),
        Fusion::GatedAttention => RGBColor(44, 160, 44),
        Fusion::Film => RGBColor(148, 103, 189),
    }
}

/// A learning curve of one setting: the finished runs' metric, averaged over seeds.
fn curve(g: &Group, s: &Setting, metric: impl Fn(&EvalRow) -> f64) -> Vec<CurvePoint> {
    let per_run: Vec<Vec<(u64, f64)>> = g.runs.iter().filter(|r| r.setting == *s && r.summary.is_some()).map(|r| r.rows.iter().map(|x| (x.episode, metric(x))).collect()).collect();
    mean_curve(&per_run)
}

/// The setting with the best mean test success of each fusion that has a finished run.
fn best_settings(table: &Table) -> Vec<(Setting, f64)> {
    let mut out = Vec::new();
    for row in &table.rows {
        let measured = table.columns.iter().zip(&row.cells).filter_map(|(column, cell)| cell.success.map(|s| (*column, s.mean)));
        let best = measured.fold(None, |b: Option<(Column, f64)>, x| match b {
            Some(b) if b.1 >= x.1 => Some(b),
            _ => Some(x),
        });
        if let Some((column, mean)) = best {
            out.push((column.setting(row.fusion), mean));
        }
    }
    out
}

fn add_chart(files: &mut Files, stem: &str, chart: &Chart) -> Result<()> {
    let (png, svg) = figures::render(chart)?;
    files.push((PathBuf::from(format!("figures/{stem}.png")), png));
    files.push((PathBuf::from(format!("figures/{stem}.svg")), svg.into_bytes()));
    Ok(())
}

fn embed(stem: &str, alt: &str) -> String {
    format!("![{alt}](figures/{stem}.png) ([SVG](figures/{stem}.svg))\n\n")
}

fn chart(title: String, y_label: &str, series: Vec<Series>, y_range: Option<(f64, f64)>, legend: SeriesLabelPosition) -> Chart {
    Chart { title, x_label: "training episodes".into(), y_label: y_label.into(), series, y_range, legend }
}

/// Figures (a)–(c): return per fusion for each of the table's columns, and the best setting of
/// each fusion.
fn curve_figures(g: &Group, table: &Table, h: &str, files: &mut Files) -> Result<String> {
    let mut md = format!("{h} Learning curves\n\nMean over seeds with a ±std band; solid lines with the trust region (TRPO), dashed without.\n\n");
    let fusions: Vec<Fusion> = table.rows.iter().filter(|r| r.cells.iter().any(|c| c.success.is_some())).map(|r| r.fusion).collect();
    for &f in &fusions {
        let series: Vec<Series> = table
            .columns
            .iter()
            .map(|&c| Series { label: c.title(), color: exploration_color(c.exploration), dashed: !c.trust_region, points: curve(g, &c.setting(f), |x| x.eval_return) })
            .filter(|s| !s.points.is_empty())
            .collect();
        let stem = format!("return_{}{}", f.name(), g.suffix);
        let title = format!("{}: evaluation return", fusion_title(f));
        add_chart(files, &stem, &chart(title.clone(), "mean evaluation return", series, None, SeriesLabelPosition::LowerRight))?;
        md.push_str(&embed(&stem, &title));
    }
    let best = best_settings(table);
    if best.is_empty() {
        return Ok(md);
    }
    let listed: Vec<String> = best.iter().map(|(s, m)| format!("{} {} ({m:.1}%)", fusion_title(s.fusion), column_title(s.exploration, s.trust_region))).collect();
    let _ = writeln!(md, "Best setting of each fusion by mean test success: {}. Its exploration is drawn with and without the trust region.\n", listed.join(", "));
    let both = |metric: fn(&EvalRow) -> f64| -> Vec<Series> {
        best.iter()
            .flat_map(|(s, _)| [true, false].map(|tr| Setting { trust_region: tr, ..*s }))
            .map(|s| Series {
                label: format!("{} {}", fusion_title(s.fusion), column_title(s.exploration, s.trust_region)),
                color: fusion_color(s.fusion),
                dashed: !s.trust_region,
                points: curve(g, &s, metric),
            })
            .filter(|s| !s.points.is_empty())
            .collect()
    };
    let stem = format!("best_return{}", g.suffix);
    add_chart(files, &stem, &chart("Best settings: evaluation return".into(), "mean evaluation return", both(|x| x.eval_return), None, SeriesLabelPosition::LowerRight))?;
    md.push_str(&embed(&stem, "best settings, evaluation return"));
    let stem = format!("best_entropy{}", g.suffix);
    add_chart(files, &stem, &chart("Best settings: policy entropy".into(), "policy entropy (nats)", both(|x| x.policy_entropy), None, SeriesLabelPosition::UpperRight))?;
    md.push_str(&embed(&stem, "best settings, policy entropy"));
    let series: Vec<Series> = best
        .iter()
        .map(|(s, _)| Series {
            label: format!("{} {}", fusion_title(s.fusion), column_title(s.exploration, s.trust_region)),
            color: fusion_color(s.fusion),
            dashed: !s.trust_region,
            points: curve(g, s, |x| 100.0 * x.eval_success),
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    let stem = format!("best_success{}", g.suffix);
    add_chart(files, &stem, &chart("Best settings: evaluation success".into(), "evaluation success (%)", series, Some((0.0, 100.0)), SeriesLabelPosition::LowerRight))?;
    md.push_str(&embed(&stem, "best settings, evaluation success"));
    Ok(md)
}

/// Each split's colour in the split figures.
fn split_color(split: &str) -> RGBColor {
    match split {
        "unseen_conditions" => RGBColor(31, 119, 180),
        "unseen_goals" => RGBColor(255, 127, 14),
        _ => RGBColor(44, 160, 44),
    }
}

fn split_title(split: &str) -> &'static str {
    match split {
        "unseen_conditions" => "unseen conditions",
        "unseen_goals" => "unseen goals",
        _ => "training's conditions and goals",
    }
}

/// Test success of every split at each checkpoint (`curves.csv`), one figure per setting that
/// has them: the runs' mean with a ±std band, and dashed the random policy on the same episodes.
fn split_figures(g: &Group, h: &str, files: &mut Files) -> Result<String> {
    let mut settings: Vec<Setting> = Vec::new();
    for r in g.runs.iter().filter(|r| !r.curves.is_empty()) {
        if !settings.contains(&r.setting) {
            settings.push(r.setting);
        }
    }
    if settings.is_empty() {
        return Ok(String::new());
    }
    settings.sort_by_key(|s| s.order());
    let mut md = format!(
        "{h} Test success by split\n\nEach checkpoint played on the final test's episodes of every split (`./launch.sh curves DIR`), \
         mean over seeds with a ±std band; dashed: a uniformly random policy on the same episodes.\n\n"
    );
    for s in &settings {
        let runs: Vec<&&Run> = g.runs.iter().filter(|r| r.setting == *s && !r.curves.is_empty()).collect();
        let mut series = Vec::new();
        for (split, _) in crate::trained::SPLITS {
            let of = |f: fn(&crate::report::curves::CurveRow) -> f64| -> Vec<CurvePoint> {
                let per_run: Vec<Vec<(u64, f64)>> = runs.iter().map(|r| r.curves.iter().filter(|c| c.split == split).map(|c| (c.episode, 100.0 * f(c))).collect()).collect();
                mean_curve(&per_run)
            };
            let points = of(|c| c.success_rate);
            if points.is_empty() {
                continue;
            }
            series.push(Series { label: split_title(split).to_string(), color: split_color(split), dashed: false, points });
            series.push(Series { label: format!("chance, {}", split_title(split)), color: split_color(split), dashed: true, points: of(|c| c.chance_success_rate) });
        }
        let stem = format!("splits_{}{}", s.slug(), g.suffix);
        let title = format!("{} {}: test success by split (n={})", fusion_title(s.fusion), column_title(s.exploration, s.trust_region), runs.len());
        add_chart(files, &stem, &chart(title.clone(), "test success (%)", series, Some((0.0, 100.0)), SeriesLabelPosition::UpperLeft))?;
        md.push_str(&embed(&stem, &title));
    }
    Ok(md)
}

/// Figure (d): greedy test episodes of the best finished run, drawn on the map.
fn route_figures(g: &Group, h: &str, files: &mut Files) -> Result<String> {
    let best = g.runs.iter().filter_map(|r| r.summary.as_ref().map(|s| (*r, s.test_success_rate))).fold(None, |b: Option<(&Run, f64)>, x| match b {
        Some(b) if b.1 >= x.1 => Some(b),
        _ => Some(x),
    });
    let Some((run, success)) = best else {
        return Ok(String::new());
    };
    let agent = TrainedAgent::load(&run.dir)?;
    let cfg = &agent.config;
    let world = std::sync::Arc::new(World::from_config(&cfg.world()).with_context(|| format!("{}: loading the run's map", run.dir.display()))?);
    let r = evaluate(&agent.model.net, &world, navrl::env::EnvSettings::from_config(&cfg.world()), test_settings(cfg, None), agent.device);
    let painter = RoutePainter::new(&world.map);
    let mut md = format!(
        "{h} Routes\n\nGreedy test episodes of the best run, `{}` (test success {:.1}% at the end of training; {:.1}% when its last checkpoint is evaluated again here), on `{}`:\n\n",
        run.name,
        100.0 * success,
        100.0 * r.success_rate,
        g.map
    );
    for (k, i) in pick(&r.episodes, ROUTES).into_iter().enumerate() {
        let img = painter.draw(&r.episodes[i], &format!("TEST EPISODE {}", i + 1));
        let stem = format!("route_{}{}", k + 1, g.suffix);
        files.push((PathBuf::from(format!("figures/{stem}.png")), encode_png(&img)?));
        let _ = writeln!(md, "![test episode {}](figures/{stem}.png)\n", i + 1);
    }
    Ok(md)
}

/// Runs drawn in the memory figure (two lines each).
const MEMORY_RUNS: usize = 6;

/// The learner's resident memory and that memory less the replay's, per run, against training
/// episodes: what shows whether memory stays bounded once the replay is full.
fn memory_figure(g: &Group, h: &str, files: &mut Files) -> Result<String> {
    const COLORS: [RGBColor; MEMORY_RUNS] =
        [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(255, 127, 14), RGBColor(148, 103, 189), RGBColor(140, 86, 75)];
    let with: Vec<&Run> = g.runs.iter().copied().filter(|r| r.rows.iter().any(|x| x.memory.is_some())).take(MEMORY_RUNS).collect();
    if with.is_empty() {
        return Ok(String::new());
    }
    let point = |x: f64, y: f64| CurvePoint { x, mean: y, std: 0.0, n: 1 };
    let mut series = Vec::new();
    let mut md = format!(
        "{h} Memory\n\nThe learner's resident memory (`perf/rss_mb`, solid) and that memory less the replay's (`perf/replay_mb`, dashed){}:\n\n\
         | run | resident, first → last evaluation | replay, first → last | resident − replay, second half of the run (min–max) |\n| --- | --- | --- | --- |\n",
        if g.runs.len() > with.len() { format!(", for the first {} runs", with.len()) } else { String::new() }
    );
    let mut top: f64 = 0.0;
    for (r, color) in with.iter().zip(COLORS) {
        let rows: Vec<(f64, Memory)> = r.rows.iter().filter_map(|x| x.memory.map(|m| (x.episode as f64, m))).collect();
        top = rows.iter().fold(top, |t, (_, m)| t.max(m.rss_mb));
        series.push(Series { label: format!("{} resident", r.name), color, dashed: false, points: rows.iter().map(|(x, m)| point(*x, m.rss_mb)).collect() });
        series.push(Series { label: format!("{} less replay", r.name), color, dashed: true, points: rows.iter().map(|(x, m)| point(*x, m.rss_mb - m.replay_mb)).collect() });
        let (first, last) = (rows[0].1, rows[rows.len() - 1].1);
        let half = &rows[rows.len() / 2..];
        let (lo, hi) = half.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, m)| (lo.min(m.rss_mb - m.replay_mb), hi.max(m.rss_mb - m.replay_mb)));
        let _ = writeln!(
            md,
            "| {} | {:.0} → {:.0} MB | {:.0} → {:.0} MB | {lo:.0}–{hi:.0} MB (episodes {}–{}) |",
            r.name,
            first.rss_mb,
            last.rss_mb,
            first.replay_mb,
            last.replay_mb,
            half[0].0,
            half[half.len() - 1].0
        );
    }
    let stem = format!("memory{}", g.suffix);
    add_chart(files, &stem, &chart(format!("Learner memory — {}", map_label(&g.map)), "MB", series, Some((0.0, (top * 1.1).max(1.0))), SeriesLabelPosition::LowerRight))?;
    md.push('\n');
    md.push_str(&embed(&stem, "learner memory"));
    Ok(md)
}

fn runs_table(g: &Group, h: &str) -> String {
    let mut md = format!(
        "{h} Runs\n\n| run | status | test success | test return | final evaluation return | training episodes | wall time |\n| --- | --- | --- | --- | --- | --- | --- |\n"
    );
    for r in &g.runs {
        let ret = r.final_eval_return().map_or("—".into(), |x| format!("{x:.2}"));
        let row = match &r.summary {
            Some(s) => format!(
                "finished | {:.1}% | {:.2} | {ret} | {} | {}",
                100.0 * s.test_success_rate,
                s.test_mean_return,
                s.train_episodes,
                fmt_seconds(s.wall_seconds)
            ),
            None => format!("unfinished | — | — | {ret} | {} | —", r.rows.last().map_or("0".into(), |x| format!("{} (last evaluation)", x.episode))),
        };
        let _ = writeln!(md, "| {} | {row} |", r.name);
    }
    md.push('\n');
    md
}

/// The sweep's resolved config when DIR is a sweep folder, else the (first) run's.
fn config_listing(dir: &Path, runs: &[Run]) -> Result<(String, String)> {
    let sweep = dir.join("config.toml");
    let path = if sweep.is_file() { sweep } else { runs[0].dir.join("config.toml") };
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok((path.display().to_string(), text))
}

/// `git rev-parse HEAD` (marked when the tree has changes), or "unknown" outside a checkout.
pub fn commit() -> String {
    let git = |args: &[&str]| std::process::Command::new("git").args(args).output().ok().filter(|o| o.status.success()).map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    match git(&["rev-parse", "HEAD"]) {
        Some(head) if !head.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{head} (with uncommitted changes)")
            } else {
                head
            }
        }
        _ => "unknown".into(),
    }
}
