//! Table I of the paper: test success per fusion (rows) and exploration × trust region
//! (columns), here as mean ± std over seeds beside the paper's single-run figure; plus the same
//! layout for the tests on held-out conditions and goals (when runs have them), the final
//! evaluation return and the wall time per run. Where summaries state it, each test cell has
//! chance beside it: a uniformly random policy's success on the same episodes.
//!
//! Runs within the paper's explorations keep the paper's six columns, so that a partial
//! reproduction still sits beside every figure of the paper. Runs with an exploration the paper
//! did not have get their columns from the runs: the explorations present (in
//! `Exploration::ALL` order), each with the trust-region values present (on before off).

use std::collections::BTreeSet;

use navrl::config::{AppearanceMode, Exploration, Fusion};
use navrl::env::SuccessRule;

use super::runs::{Run, RunSummary, Setting, SplitSummary};
use super::stats::Spread;

/// A column of the table: an exploration with the trust region on or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Column {
    pub exploration: Exploration,
    pub trust_region: bool,
}

impl Column {
    const fn new(exploration: Exploration, trust_region: bool) -> Column {
        Column { exploration, trust_region }
    }

    pub fn title(self) -> String {
        column_title(self.exploration, self.trust_region)
    }

    pub fn slug(self) -> String {
        column_slug(self.exploration, self.trust_region)
    }

    /// The setting of this column in the row of `fusion`.
    pub fn setting(self, fusion: Fusion) -> Setting {
        Setting { fusion, exploration: self.exploration, trust_region: self.trust_region }
    }
}

/// Table I's columns, in the paper's order.
pub const PAPER_COLUMNS: [Column; 6] = [
    Column::new(Exploration::EpsilonGreedy, true),
    Column::new(Exploration::EpsilonGreedy, false),
    Column::new(Exploration::Categorical, true),
    Column::new(Exploration::Categorical, false),
    Column::new(Exploration::EpsilonCategorical, true),
    Column::new(Exploration::EpsilonCategorical, false),
];

/// The paper's rows; FiLM is this project's addition and gets a row only when it was run.
const PAPER_ROWS: [Fusion; 3] = [Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention];

/// Table I of the paper: test success in percent, one run per cell, in [`PAPER_COLUMNS`] order.
fn paper_row(fusion: Fusion) -> Option<[f64; 6]> {
    match fusion {
        Fusion::Concat => Some([38.0, 62.0, 47.0, 66.0, 65.0, 43.0]),
        Fusion::Hadamard => Some([80.0, 63.0, 85.0, 4.0, 94.0, 68.0]),
        Fusion::GatedAttention => Some([64.0, 1.0, 5.0, 98.0, 99.0, 14.0]),
        Fusion::Film => None,
    }
}

/// The paper's test success (percent) of a setting; `None` for settings it did not run.
pub fn paper_success(fusion: Fusion, column: Column) -> Option<f64> {
    let c = PAPER_COLUMNS.iter().position(|&x| x == column)?;
    paper_row(fusion).map(|row| row[c])
}

/// The columns of a table of these runs (see the module's documentation).
pub fn columns(runs: &[&Run]) -> Vec<Column> {
    let within_paper = runs.iter().all(|r| PAPER_COLUMNS.iter().any(|c| c.exploration == r.setting.exploration));
    if within_paper {
        return PAPER_COLUMNS.to_vec();
    }
    let explorations = Exploration::ALL.into_iter().filter(|&e| runs.iter().any(|r| r.setting.exploration == e));
    let trust: Vec<bool> = [true, false].into_iter().filter(|&tr| runs.iter().any(|r| r.setting.trust_region == tr)).collect();
    explorations.flat_map(|e| trust.iter().map(move |&tr| Column::new(e, tr))).collect()
}

pub fn fusion_title(f: Fusion) -> &'static str {
    match f {
        Fusion::Concat => "concat",
        Fusion::Hadamard => "hadamard",
        Fusion::GatedAttention => "gated attention",
        Fusion::Film => "film",
    }
}

pub fn exploration_title(e: Exploration) -> &'static str {
    match e {
        Exploration::EpsilonGreedy => "ε-greedy",
        Exploration::Categorical => "categorical",
        Exploration::EpsilonCategorical => "ε-categorical",
        Exploration::Adaptive => "adaptive ε",
    }
}

/// `ε-greedy TRPO`, `categorical no TRPO`, … (the paper's names for the trust region on/off).
pub fn column_title(e: Exploration, trust_region: bool) -> String {
    format!("{} {}", exploration_title(e), if trust_region { "TRPO" } else { "no TRPO" })
}

/// Short machine name of a column, for CSV headers: `epsilon_greedy_trpo`.
pub fn column_slug(e: Exploration, trust_region: bool) -> String {
    format!("{}_{}", e.name(), if trust_region { "trpo" } else { "no_trpo" })
}

/// A test split held out of training, which `summary.json` reports beside the main test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeldOut {
    Conditions,
    Goals,
}

impl HeldOut {
    pub const ALL: [HeldOut; 2] = [HeldOut::Conditions, HeldOut::Goals];

    /// `unseen conditions`, as in the tables' titles.
    pub fn title(self) -> &'static str {
        match self {
            HeldOut::Conditions => "unseen conditions",
            HeldOut::Goals => "unseen goals",
        }
    }

    /// The metric's name in table.csv.
    fn metric(self) -> &'static str {
        match self {
            HeldOut::Conditions => "test_unseen_conditions_pct",
            HeldOut::Goals => "test_unseen_goals_pct",
        }
    }

    /// The name in table.csv of chance on the split.
    fn chance_metric(self) -> &'static str {
        match self {
            HeldOut::Conditions => "test_unseen_conditions_chance_pct",
            HeldOut::Goals => "test_unseen_goals_chance_pct",
        }
    }

    fn of(self, s: &RunSummary) -> Option<SplitSummary> {
        match self {
            HeldOut::Conditions => s.test_unseen_conditions,
            HeldOut::Goals => s.test_unseen_goals,
        }
    }

    pub fn cell(self, c: &Cell) -> HeldOutCell {
        match self {
            HeldOut::Conditions => c.unseen_conditions,
            HeldOut::Goals => c.unseen_goals,
        }
    }

    pub fn gap(self, t: &Table) -> Option<Gap> {
        match self {
            HeldOut::Conditions => t.conditions_gap,
            HeldOut::Goals => t.goals_gap,
        }
    }
}

/// What the finished runs of one setting give on a held-out test split.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HeldOutCell {
    /// Test success on the split, percent.
    pub success: Option<Spread>,
    /// A uniformly random policy's success on the same episodes, percent.
    pub chance: Option<Spread>,
    /// Test success on training's conditions and goals minus on the split, percentage points,
    /// over the runs tested on both.
    pub drop: Option<Spread>,
}

/// Test success over all finished runs tested on training's conditions and goals and on a
/// held-out split, percent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gap {
    pub runs: usize,
    pub seen: f64,
    pub unseen: f64,
    /// A uniformly random policy's success on each test's episodes, percent, over those of
    /// the runs whose summaries state both.
    pub chance: Option<(f64, f64)>,
}

/// What the finished runs of one setting give.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cell {
    /// Test success, percent.
    pub success: Option<Spread>,
    /// A uniformly random policy's success on the same test episodes, percent.
    pub chance: Option<Spread>,
    pub unseen_conditions: HeldOutCell,
    pub unseen_goals: HeldOutCell,
    pub final_return: Option<Spread>,
    pub wall_seconds: Option<Spread>,
    /// The paper's test success, percent.
    pub paper: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub fusion: Fusion,
    /// One per column of the table, in its order.
    pub cells: Vec<Cell>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<Column>,
    pub rows: Vec<Row>,
    /// The distinct appearance modes of the finished runs, sorted.
    pub appearances: Vec<String>,
    /// The distinct success rules (in words) of the finished runs, sorted.
    pub success_rules: Vec<String>,
    pub conditions_gap: Option<Gap>,
    pub goals_gap: Option<Gap>,
}

/// A finished run with its summary.
type Done<'a> = (&'a Run, &'a RunSummary);

impl Table {
    /// Cells from the finished runs (those with `summary.json`); unfinished runs are left out.
    pub fn build(runs: &[&Run]) -> Table {
        Table::build_with(runs, columns(runs))
    }

    /// The same with the columns given, so that the tables of several maps line up.
    pub fn build_with(runs: &[&Run], columns: Vec<Column>) -> Table {
        let mut fusions: Vec<Fusion> = PAPER_ROWS.to_vec();
        for r in runs {
            if !fusions.contains(&r.setting.fusion) {
                fusions.push(r.setting.fusion);
            }
        }
        fusions.sort_by_key(|f| Fusion::ALL.iter().position(|x| x == f));
        let done: Vec<Done> = runs.iter().filter_map(|r| r.summary.as_ref().map(|s| (*r, s))).collect();
        let rows = fusions.into_iter().map(|fusion| Row { fusion, cells: columns.iter().map(|&c| cell(&done, fusion, c)).collect() }).collect();
        let distinct = |f: fn(&Run) -> String| done.iter().map(|(r, _)| f(r)).collect::<BTreeSet<String>>().into_iter().collect();
        Table {
            columns,
            rows,
            appearances: distinct(Run::appearance),
            success_rules: distinct(Run::success_rule),
            conditions_gap: gap(&done, HeldOut::Conditions),
            goals_gap: gap(&done, HeldOut::Goals),
        }
    }

    /// Whether some finished run was tested on the held-out split.
    pub fn has(&self, h: HeldOut) -> bool {
        self.rows.iter().any(|r| r.cells.iter().any(|c| h.cell(c).success.is_some()))
    }

    fn held_out(&self) -> Vec<HeldOut> {
        HeldOut::ALL.into_iter().filter(|&h| self.has(h)).collect()
    }

    /// Whether some finished run's summary states chance.
    pub fn has_chance(&self) -> bool {
        self.rows.iter().any(|r| r.cells.iter().any(|c| c.chance.is_some() || HeldOut::ALL.iter().any(|h| h.cell(c).chance.is_some())))
    }

    /// The tables in Markdown, after a line on the runs' world when it is not the paper's.
    pub fn markdown(&self) -> String {
        let mut out = self.world_line();
        let held_out = self.held_out();
        let what = if held_out.is_empty() { "Test success (%)" } else { "Test success on training's conditions and goals (%)" };
        let chance = if self.has_chance() { " · chance, a uniformly random policy on the same episodes (mean over seeds)" } else { "" };
        out.push_str(&format!("{what}, mean ± std over seeds (n = finished runs) · the paper's single run{chance}:\n\n"));
        out.push_str(&self.grid(|c| {
            let paper = c.paper.map_or("—".to_string(), |p| format!("{p:.0}"));
            format!("{} · paper {paper}{}", fmt_spread(c.success, 1), fmt_chance(c.chance))
        }));
        for h in held_out {
            out.push_str(&format!("\nTest success on {} (%), mean ± std over seeds{}:\n\n", h.title(), if chance.is_empty() { "" } else { " · chance" }));
            out.push_str(&self.grid(|c| format!("{}{}", fmt_spread(h.cell(c).success, 1), fmt_chance(h.cell(c).chance))));
        }
        out.push_str("\nFinal evaluation return (the last evaluation of training), mean ± std over seeds:\n\n");
        out.push_str(&self.grid(|c| fmt_spread(c.final_return, 2)));
        out.push_str("\nWall time per run, mean ± std:\n\n");
        out.push_str(&self.grid(|c| fmt_duration(c.wall_seconds)));
        out
    }

    /// The appearance and success rule of the runs, when they are not the paper's (a fixed
    /// picture per place, the goal in fewer than 10 actions); empty otherwise.
    pub fn world_line(&self) -> String {
        let paper_appearance = AppearanceMode::Fixed.name();
        let paper_rule = SuccessRule::BelowActions(10).describe();
        let papers = self.appearances.iter().all(|a| a == paper_appearance) && self.success_rules.iter().all(|r| *r == paper_rule);
        if papers {
            return String::new();
        }
        let differ = |n: usize| if n > 1 { " (the runs differ)" } else { "" };
        let appearances: Vec<String> = self.appearances.iter().map(|a| format!("`{a}`")).collect();
        format!(
            "Appearance {}{} · success rule: {}{} (the paper's: `{paper_appearance}` · {paper_rule}).\n\n",
            appearances.join(", "),
            differ(appearances.len()),
            self.success_rules.join("; "),
            differ(self.success_rules.len())
        )
    }

    fn grid(&self, cell: impl Fn(&Cell) -> String) -> String {
        let mut out = String::from("| fusion |");
        for c in &self.columns {
            out.push_str(&format!(" {} |", c.title()));
        }
        out.push_str("\n| --- |");
        out.push_str(&" --- |".repeat(self.columns.len()));
        out.push('\n');
        for row in &self.rows {
            out.push_str(&format!("| {} |", fusion_title(row.fusion)));
            for c in &row.cells {
                out.push_str(&format!(" {} |", cell(c)));
            }
            out.push('\n');
        }
        out
    }

    /// The tables' layout as CSV: a row per (metric, fusion), four fields per column (mean,
    /// std, n, the paper's value); empty where there is nothing.
    pub fn csv(&self, map: &str) -> String {
        let mut out = String::from("map,metric,fusion");
        for c in &self.columns {
            let c = c.slug();
            out.push_str(&format!(",{c}_mean,{c}_std,{c}_n,{c}_paper"));
        }
        out.push('\n');
        type Metric = (&'static str, fn(&Cell) -> Option<Spread>, bool);
        let chance = self.has_chance();
        let mut metrics: Vec<Metric> = vec![("test_success_pct", |c| c.success, true)];
        if chance {
            metrics.push(("test_chance_pct", |c| c.chance, false));
        }
        for h in self.held_out() {
            type Get = fn(&Cell) -> Option<Spread>;
            let (get, get_chance): (Get, Get) = match h {
                HeldOut::Conditions => (|c| c.unseen_conditions.success, |c| c.unseen_conditions.chance),
                HeldOut::Goals => (|c| c.unseen_goals.success, |c| c.unseen_goals.chance),
            };
            metrics.push((h.metric(), get, false));
            if chance {
                metrics.push((h.chance_metric(), get_chance, false));
            }
        }
        metrics.push(("final_eval_return", |c| c.final_return, false));
        metrics.push(("wall_seconds", |c| c.wall_seconds, false));
        for (metric, get, with_paper) in metrics {
            for row in &self.rows {
                out.push_str(&format!("{},{metric},{}", csv_field(map), row.fusion.name()));
                for c in &row.cells {
                    let s = get(c);
                    let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.4}"));
                    let paper = if with_paper { num(c.paper) } else { String::new() };
                    out.push_str(&format!(",{},{},{},{paper}", num(s.map(|s| s.mean)), num(s.and_then(|s| s.std)), s.map_or(0, |s| s.n)));
                }
                out.push('\n');
            }
        }
        out
    }
}

/// The cell of `column` in the row of `fusion`, from the finished runs of that setting.
fn cell(done: &[Done], fusion: Fusion, column: Column) -> Cell {
    let setting = column.setting(fusion);
    let mine: Vec<Done> = done.iter().copied().filter(|(r, _)| r.setting == setting).collect();
    let of = |f: &dyn Fn(&Run, &RunSummary) -> Option<f64>| Spread::of(&mine.iter().filter_map(|(r, s)| f(r, s)).collect::<Vec<f64>>());
    Cell {
        success: of(&|_, s| Some(s.test_success_rate)).map(|s| s.scaled(100.0)),
        chance: of(&|_, s| s.test_chance_success_rate).map(|s| s.scaled(100.0)),
        unseen_conditions: held_out_cell(&mine, HeldOut::Conditions),
        unseen_goals: held_out_cell(&mine, HeldOut::Goals),
        final_return: of(&|r, _| r.final_eval_return()),
        wall_seconds: of(&|_, s| Some(s.wall_seconds)),
        paper: paper_success(fusion, column),
    }
}

fn held_out_cell(done: &[Done], h: HeldOut) -> HeldOutCell {
    let of = |f: &dyn Fn(&RunSummary, SplitSummary) -> f64| Spread::of(&done.iter().filter_map(|(_, s)| h.of(s).map(|x| f(s, x))).collect::<Vec<f64>>()).map(|s| s.scaled(100.0));
    let chance = Spread::of(&done.iter().filter_map(|(_, s)| h.of(s).and_then(|x| x.chance_success_rate)).collect::<Vec<f64>>()).map(|s| s.scaled(100.0));
    HeldOutCell { success: of(&|_, x| x.success_rate), chance, drop: of(&|s, x| s.test_success_rate - x.success_rate) }
}

/// Mean test success (percent) on training's conditions and goals and on the held-out split,
/// over the finished runs with finite values for both.
fn gap(done: &[Done], h: HeldOut) -> Option<Gap> {
    let both: Vec<(f64, f64)> = done.iter().filter_map(|(_, s)| h.of(s).map(|x| (s.test_success_rate, x.success_rate))).filter(|(a, b)| a.is_finite() && b.is_finite()).collect();
    if both.is_empty() {
        return None;
    }
    let n = both.len() as f64;
    let chances: Vec<(f64, f64)> = done.iter().filter_map(|(_, s)| Some((s.test_chance_success_rate?, h.of(s)?.chance_success_rate?))).collect();
    let m = chances.len() as f64;
    let chance = (!chances.is_empty()).then(|| (100.0 * chances.iter().map(|x| x.0).sum::<f64>() / m, 100.0 * chances.iter().map(|x| x.1).sum::<f64>() / m));
    Some(Gap { runs: both.len(), seen: 100.0 * both.iter().map(|x| x.0).sum::<f64>() / n, unseen: 100.0 * both.iter().map(|x| x.1).sum::<f64>() / n, chance })
}

/// `52.0 ± 3.1 (n=3)`; one seed has no spread: `52.0 (n=1)`; no run: `—`.
pub fn fmt_spread(s: Option<Spread>, decimals: usize) -> String {
    match s {
        None => "—".into(),
        Some(Spread { n, mean, std: Some(sd) }) => format!("{mean:.decimals$} ± {sd:.decimals$} (n={n})"),
        Some(Spread { n, mean, std: None }) => format!("{mean:.decimals$} (n={n})"),
    }
}

/// ` · chance 6.3` beside a success cell, from the runs that state it; nothing where none does.
/// Chance varies with the seed only through the episodes drawn, so its mean is enough.
pub fn fmt_chance(s: Option<Spread>) -> String {
    s.map_or(String::new(), |s| format!(" · chance {:.1}", s.mean))
}

/// The unit that suits a duration of `seconds`: its factor and name.
fn duration_unit(seconds: f64) -> (f64, &'static str) {
    if seconds >= 7200.0 {
        (1.0 / 3600.0, " h")
    } else if seconds >= 120.0 {
        (1.0 / 60.0, " min")
    } else {
        (1.0, " s")
    }
}

/// One duration: `37.2 min`.
pub fn fmt_seconds(seconds: f64) -> String {
    let (k, unit) = duration_unit(seconds);
    format!("{:.1}{unit}", seconds * k)
}

/// Wall time over seeds in the unit that suits it: seconds, minutes or hours.
pub fn fmt_duration(s: Option<Spread>) -> String {
    let Some(s) = s else { return "—".into() };
    let (k, unit) = duration_unit(s.mean);
    let s = s.scaled(k);
    match s.std {
        Some(sd) => format!("{:.1}{unit} ± {sd:.1} (n={})", s.mean, s.n),
        None => format!("{:.1}{unit} (n={})", s.mean, s.n),
    }
}

/// Quotes a CSV field when it needs it.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::report::runs::{EvalRow, RunSummary};

    pub(crate) fn run(fusion: Fusion, exploration: Exploration, trust_region: bool, success: Option<f64>, final_return: f64) -> Run {
        let mut config = navrl::config::Config::default_config();
        config.model.fusion = fusion;
        config.exploration.exploration = exploration;
        config.learner.trust_region = trust_region;
        Run {
            dir: "x".into(),
            name: "x".into(),
            config,
            setting: Setting { fusion, exploration, trust_region },
            summary: success.map(|s| RunSummary { test_success_rate: s, test_mean_return: 0.0, train_episodes: 300, wall_seconds: 60.0 * s, ..Default::default() }),
            rows: vec![EvalRow { episode: 100, eval_return: -5.0, eval_success: 0.0, policy_entropy: 1.0, memory: None }, EvalRow { episode: 200, eval_return: final_return, eval_success: 0.5, policy_entropy: 0.5, memory: None }],
            curves: vec![],
        }
    }

    /// A finished run tested on held-out conditions and/or goals, in a world that is not the paper's.
    fn split_run(fusion: Fusion, exploration: Exploration, trust_region: bool, seen: f64, conditions: Option<f64>, goals: Option<f64>) -> Run {
        let mut r = run(fusion, exploration, trust_region, Some(seen), 1.0);
        let split = |x: Option<f64>| x.map(|success_rate| SplitSummary { success_rate, mean_return: 0.0, mean_length: 8.0, episodes: 40, chance_success_rate: None });
        if let Some(s) = r.summary.as_mut() {
            s.appearance = Some("per_visit".into());
            s.success_rule = Some("goal within shortest path + 2 actions".into());
            s.test_unseen_conditions = split(conditions);
            s.test_unseen_goals = split(goals);
        }
        r
    }

    /// Every setting of the paper, two seeds each, with made-up results that differ by cell.
    pub(crate) fn paper_grid() -> Vec<Run> {
        let mut runs = Vec::new();
        let mut k = 0.0;
        for f in PAPER_ROWS {
            for c in PAPER_COLUMNS {
                for seed in 0..2 {
                    k += 1.0;
                    let mut r = run(f, c.exploration, c.trust_region, Some(((k * 0.037) % 1.0) + 0.001 * seed as f64), k * 0.5 - 3.0);
                    if let Some(s) = r.summary.as_mut() {
                        s.wall_seconds = 50.0 * k + seed as f64 * 7.0;
                    }
                    runs.push(r);
                }
            }
        }
        runs
    }

    #[test]
    fn the_papers_grid_keeps_the_papers_tables_to_the_byte() {
        let runs = paper_grid();
        let t = Table::build(&runs.iter().collect::<Vec<&Run>>());
        assert_eq!(t.columns, PAPER_COLUMNS.to_vec());
        assert_eq!((t.appearances.as_slice(), t.success_rules.as_slice()), (&["fixed".to_string()][..], &["goal in fewer than 10 actions".to_string()][..]));
        assert!(t.world_line().is_empty() && !t.has(HeldOut::Conditions) && !t.has(HeldOut::Goals));
        // Written by the table code before columns followed the runs.
        assert_eq!(t.markdown(), include_str!("testdata/paper_grid_table.md"));
        assert_eq!(t.csv("builtin:town02"), include_str!("testdata/paper_grid_table.csv"));
        // A partial run of the paper's explorations still shows all of the paper's columns.
        let some: Vec<&Run> = runs.iter().filter(|r| r.setting.exploration == Exploration::Categorical && r.setting.trust_region).collect();
        assert_eq!(columns(&some), PAPER_COLUMNS.to_vec());
        assert_eq!(columns(&[]), PAPER_COLUMNS.to_vec());
    }

    #[test]
    fn explorations_beyond_the_papers_take_their_columns_from_the_runs() {
        // Listed out of order, and without ε-greedy: the columns follow Exploration::ALL.
        let mut runs = Vec::new();
        for e in [Exploration::Adaptive, Exploration::EpsilonCategorical, Exploration::Categorical] {
            for tr in [false, true] {
                runs.push(run(Fusion::Hadamard, e, tr, Some(0.5), 1.0));
            }
        }
        runs.push(run(Fusion::GatedAttention, Exploration::Adaptive, true, None, 1.0));
        let refs: Vec<&Run> = runs.iter().collect();
        let t = Table::build(&refs);
        let want: Vec<Column> = [Exploration::Categorical, Exploration::EpsilonCategorical, Exploration::Adaptive].into_iter().flat_map(|e| [Column::new(e, true), Column::new(e, false)]).collect();
        assert_eq!(t.columns, want);
        assert!(t.rows.iter().all(|r| r.cells.len() == 6));
        let md = t.markdown();
        assert!(md.starts_with("Test success (%), mean ± std"), "{md}");
        assert!(md.contains("| fusion | categorical TRPO | categorical no TRPO | ε-categorical TRPO | ε-categorical no TRPO | adaptive ε TRPO | adaptive ε no TRPO |\n| --- | --- | --- | --- | --- | --- | --- |\n"), "{md}");
        assert!(md.contains("| hadamard | 50.0 (n=1) · paper 85 | 50.0 (n=1) · paper 4 | 50.0 (n=1) · paper 94 | 50.0 (n=1) · paper 68 | 50.0 (n=1) · paper — | 50.0 (n=1) · paper — |"), "{md}");
        assert!(md.contains("| gated attention | — · paper 5 | — · paper 98 | — · paper 99 | — · paper 14 | — · paper — | — · paper — |"), "{md}");
        let csv = t.csv("m");
        assert!(csv.starts_with("map,metric,fusion,categorical_trpo_mean,categorical_trpo_std,categorical_trpo_n,categorical_trpo_paper,"), "{csv}");
        assert!(csv.lines().next().unwrap().ends_with(",adaptive_no_trpo_mean,adaptive_no_trpo_std,adaptive_no_trpo_n,adaptive_no_trpo_paper"), "{csv}");
        assert!(csv.contains("\nm,test_success_pct,hadamard,50.0000,,1,85.0000,50.0000,,1,4.0000,50.0000,,1,94.0000,50.0000,,1,68.0000,50.0000,,1,,50.0000,,1,\n"), "{csv}");

        // Only the trust-region values that were run.
        let on: Vec<&Run> = refs.iter().copied().filter(|r| r.setting.trust_region).collect();
        assert_eq!(columns(&on), vec![Column::new(Exploration::Categorical, true), Column::new(Exploration::EpsilonCategorical, true), Column::new(Exploration::Adaptive, true)]);
        assert_eq!(paper_success(Fusion::Concat, Column::new(Exploration::Adaptive, true)), None);
        assert_eq!(paper_success(Fusion::Film, Column::new(Exploration::Categorical, true)), None);
        assert_eq!(paper_success(Fusion::GatedAttention, Column::new(Exploration::Categorical, false)), Some(98.0));
    }

    #[test]
    fn held_out_tables_appear_only_when_a_summary_has_them() {
        let plain = [run(Fusion::Hadamard, Exploration::Adaptive, true, Some(0.8), 1.0)];
        let t = Table::build(&plain.iter().collect::<Vec<&Run>>());
        let (md, csv) = (t.markdown(), t.csv("m"));
        assert!(!md.contains("unseen") && !csv.contains("unseen") && md.starts_with("Test success (%)"), "{md}");
        assert_eq!(t.conditions_gap, None);

        let runs = [
            // Two seeds on unseen conditions: 50 and 30 → 40 ± 14.1; drops 30 and 20 → 25 ± 7.1.
            split_run(Fusion::Hadamard, Exploration::Adaptive, true, 0.8, Some(0.5), None),
            split_run(Fusion::Hadamard, Exploration::Adaptive, true, 0.5, Some(0.3), Some(0.2)),
            split_run(Fusion::Concat, Exploration::Categorical, false, 0.9, Some(0.9), None),
            // Unfinished: left out.
            run(Fusion::Concat, Exploration::Categorical, false, None, 1.0),
        ];
        let t = Table::build(&runs.iter().collect::<Vec<&Run>>());
        assert!(t.has(HeldOut::Conditions) && t.has(HeldOut::Goals));
        let c = t.rows[1].cells[2];
        assert_eq!(t.columns[2], Column::new(Exploration::Adaptive, true));
        let u = c.unseen_conditions.success.unwrap();
        assert_eq!(u.n, 2);
        assert!((u.mean - 40.0).abs() < 1e-9 && (u.std.unwrap() - 200f64.sqrt()).abs() < 1e-9, "{u:?}");
        let d = c.unseen_conditions.drop.unwrap();
        assert!((d.mean - 25.0).abs() < 1e-9 && (d.std.unwrap() - 50f64.sqrt()).abs() < 1e-9, "{d:?}");
        assert_eq!(c.unseen_goals.success.map(|s| s.n), Some(1));
        // Over the three runs: seen (80 + 50 + 90) / 3, unseen (50 + 30 + 90) / 3.
        let g = t.conditions_gap.unwrap();
        assert_eq!(g.runs, 3);
        assert!((g.seen - 220.0 / 3.0).abs() < 1e-9 && (g.unseen - 170.0 / 3.0).abs() < 1e-9, "{g:?}");
        assert_eq!(t.goals_gap.map(|g| g.runs), Some(1));

        let md = t.markdown();
        assert!(md.starts_with("Appearance `per_visit` · success rule: goal within shortest path + 2 actions (the paper's: `fixed` · goal in fewer than 10 actions).\n\nTest success on training's conditions and goals (%), mean ± std over seeds (n = finished runs) · the paper's single run:\n\n"), "{md}");
        assert!(md.contains("\nTest success on unseen conditions (%), mean ± std over seeds:\n\n| fusion | categorical TRPO |"), "{md}");
        assert!(md.contains("| hadamard | — | — | 40.0 ± 14.1 (n=2) | — |\n"), "{md}");
        assert!(md.contains("| concat | — | 90.0 (n=1) | — | — |\n"), "{md}");
        assert!(md.contains("\nTest success on unseen goals (%), mean ± std over seeds:\n\n"), "{md}");
        assert!(md.contains("| hadamard | — | — | 20.0 (n=1) | — |\n"), "{md}");
        let order: Vec<usize> = ["on training's", "on unseen conditions", "on unseen goals", "Final evaluation", "Wall time"].iter().map(|s| md.find(s).unwrap()).collect();
        assert!(order.windows(2).all(|w| w[0] < w[1]), "{md}");

        let csv = t.csv("m");
        let metrics: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').nth(1).unwrap()).collect();
        assert_eq!(metrics.len(), 5 * 3);
        assert_eq!(metrics.iter().step_by(3).copied().collect::<Vec<_>>(), ["test_success_pct", "test_unseen_conditions_pct", "test_unseen_goals_pct", "final_eval_return", "wall_seconds"]);
        assert!(csv.contains("\nm,test_unseen_conditions_pct,hadamard,,,0,,,,0,,40.0000,14.1421,2,,,,0,\n"), "{csv}");
        assert!(csv.contains("\nm,test_unseen_goals_pct,hadamard,,,0,,,,0,,20.0000,,1,,,,0,\n"), "{csv}");
    }

    #[test]
    fn chance_sits_beside_each_test_where_summaries_state_it() {
        let mut runs = [
            split_run(Fusion::Hadamard, Exploration::Adaptive, true, 0.8, Some(0.5), Some(0.4)),
            split_run(Fusion::Hadamard, Exploration::Adaptive, true, 0.5, Some(0.3), Some(0.2)),
        ];
        for (r, k) in runs.iter_mut().zip([0.0, 0.1]) {
            let s = r.summary.as_mut().unwrap();
            // Seen 5 and 15 → 10; unseen conditions 4 and 14 → 9; unseen goals 2 and 12 → 7.
            s.test_chance_success_rate = Some(0.05 + k);
            s.test_unseen_conditions.as_mut().unwrap().chance_success_rate = Some(0.04 + k);
            s.test_unseen_goals.as_mut().unwrap().chance_success_rate = Some(0.02 + k);
        }
        let t = Table::build(&runs.iter().collect::<Vec<&Run>>());
        assert!(t.has_chance());
        assert_eq!(t.columns, [Column::new(Exploration::Adaptive, true)]);
        let c = t.rows[1].cells[0];
        assert!((c.chance.unwrap().mean - 10.0).abs() < 1e-9 && c.chance.unwrap().n == 2, "{c:?}");
        assert!((c.unseen_goals.chance.unwrap().mean - 7.0).abs() < 1e-9, "{c:?}");
        let md = t.markdown();
        assert!(md.contains("the paper's single run · chance, a uniformly random policy on the same episodes (mean over seeds):"), "{md}");
        assert!(md.contains("| hadamard | 65.0 ± 21.2 (n=2) · paper — · chance 10.0 |\n"), "{md}");
        assert!(md.contains("| concat | — · paper — |\n"), "a cell without runs has no chance: {md}");
        assert!(md.contains("| hadamard | 40.0 ± 14.1 (n=2) · chance 9.0 |\n"), "{md}");
        assert!(md.contains("| hadamard | 30.0 ± 14.1 (n=2) · chance 7.0 |\n"), "{md}");
        let csv = t.csv("m");
        let metrics: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').nth(1).unwrap()).step_by(3).collect();
        assert_eq!(metrics, ["test_success_pct", "test_chance_pct", "test_unseen_conditions_pct", "test_unseen_conditions_chance_pct", "test_unseen_goals_pct", "test_unseen_goals_chance_pct", "final_eval_return", "wall_seconds"]);
        assert!(csv.contains("\nm,test_unseen_goals_chance_pct,hadamard,7.0000,7.0711,2,\n"), "{csv}");
        // Summaries from before chance: no chance anywhere.
        let old = [split_run(Fusion::Hadamard, Exploration::Adaptive, true, 0.8, Some(0.5), None)];
        let t = Table::build(&old.iter().collect::<Vec<&Run>>());
        assert!(!t.has_chance() && !t.markdown().contains("chance") && !t.csv("m").contains("chance"));
    }

    #[test]
    fn the_world_line_lists_what_the_runs_differ_in() {
        let mut a = run(Fusion::Concat, Exploration::Categorical, true, Some(0.5), 1.0);
        let b = split_run(Fusion::Concat, Exploration::Categorical, false, 0.5, None, None);
        let t = Table::build(&[&a, &b]);
        assert_eq!(t.world_line(), "Appearance `fixed`, `per_visit` (the runs differ) · success rule: goal in fewer than 10 actions; goal within shortest path + 2 actions (the runs differ) (the paper's: `fixed` · goal in fewer than 10 actions).\n\n");
        // A summary from before the fields takes them from the run's config, which here is the paper's.
        a.summary.as_mut().unwrap().appearance = None;
        assert!(Table::build(&[&a]).world_line().is_empty());
        a.config.env.appearance = AppearanceMode::Variants;
        assert!(Table::build(&[&a]).world_line().starts_with("Appearance `variants` · success rule: goal in fewer than 10 actions (the paper's"));
    }

    #[test]
    fn cells_average_finished_seeds_in_the_papers_layout() {
        let runs = [
            run(Fusion::Hadamard, Exploration::Categorical, false, Some(0.5), 1.0),
            run(Fusion::Hadamard, Exploration::Categorical, false, Some(0.7), 3.0),
            run(Fusion::Hadamard, Exploration::Categorical, false, None, 9.0),
            run(Fusion::Concat, Exploration::EpsilonGreedy, true, Some(0.25), 2.0),
        ];
        let refs: Vec<&Run> = runs.iter().collect();
        let t = Table::build(&refs);
        assert_eq!(t.rows.iter().map(|r| r.fusion).collect::<Vec<_>>(), vec![Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention], "film only when run");
        // hadamard, categorical, no TRPO is column 3; the unfinished run is left out.
        let c = t.rows[1].cells[3];
        let s = c.success.unwrap();
        assert_eq!(s.n, 2);
        assert!((s.mean - 60.0).abs() < 1e-9 && (s.std.unwrap() - 200f64.sqrt()).abs() < 1e-9);
        assert_eq!(c.final_return.unwrap().mean, 2.0);
        assert_eq!(c.paper, Some(4.0));
        assert_eq!(t.rows[0].cells[0].paper, Some(38.0));
        assert_eq!(t.rows[2].cells[4].paper, Some(99.0));
        assert!(t.rows[2].cells[4].success.is_none());

        let md = t.markdown();
        assert!(md.contains("| fusion | ε-greedy TRPO | ε-greedy no TRPO | categorical TRPO | categorical no TRPO | ε-categorical TRPO | ε-categorical no TRPO |"), "{md}");
        assert!(md.contains("| concat | 25.0 (n=1) · paper 38 | — · paper 62 |"), "{md}");
        assert!(md.contains("| 60.0 ± 14.1 (n=2) · paper 4 |"), "{md}");
        assert!(md.contains("| 15.0 s (n=1) |"), "{md}");

        let csv = t.csv("builtin:town02");
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 3 * 3);
        assert!(lines[0].starts_with("map,metric,fusion,epsilon_greedy_trpo_mean,epsilon_greedy_trpo_std,epsilon_greedy_trpo_n,epsilon_greedy_trpo_paper,"));
        assert!(lines[1].starts_with("builtin:town02,test_success_pct,concat,25.0000,,1,38.0000,,,0,62.0000,"), "{}", lines[1]);
        assert!(lines[2].contains(",60.0000,14.1421,2,4.0000,"), "{}", lines[2]);
        assert!(lines[4].starts_with("builtin:town02,final_eval_return,concat,2.0000,,1,,"), "{}", lines[4]);
    }

    #[test]
    fn durations_pick_a_unit() {
        let s = |mean: f64, std: Option<f64>| Some(Spread { n: 2, mean, std });
        assert_eq!(fmt_duration(s(30.0, Some(1.0))), "30.0 s ± 1.0 (n=2)");
        assert_eq!(fmt_duration(s(600.0, Some(60.0))), "10.0 min ± 1.0 (n=2)");
        assert_eq!(fmt_duration(s(9000.0, None)), "2.5 h (n=2)");
        assert_eq!(fmt_duration(None), "—");
        assert_eq!(fmt_seconds(2214.0), "36.9 min");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
    }
}
