//! Table I of the paper: test success per fusion (rows) and exploration × trust region
//! (columns), here as mean ± std over seeds beside the paper's single-run figure; plus the same
//! layout for the final evaluation return and the wall time per run.

use navrl::config::{Exploration, Fusion};

use super::runs::{Run, Setting};
use super::stats::Spread;

/// Table I's columns, in the paper's order.
pub const COLUMNS: [(Exploration, bool); 6] = [
    (Exploration::EpsilonGreedy, true),
    (Exploration::EpsilonGreedy, false),
    (Exploration::Categorical, true),
    (Exploration::Categorical, false),
    (Exploration::EpsilonCategorical, true),
    (Exploration::EpsilonCategorical, false),
];

/// The paper's rows; FiLM is this project's addition and gets a row only when it was run.
const PAPER_ROWS: [Fusion; 3] = [Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention];

/// Table I of the paper: test success in percent, one run per cell, in [`COLUMNS`] order.
pub fn paper_success(fusion: Fusion) -> Option<[f64; 6]> {
    match fusion {
        Fusion::Concat => Some([38.0, 62.0, 47.0, 66.0, 65.0, 43.0]),
        Fusion::Hadamard => Some([80.0, 63.0, 85.0, 4.0, 94.0, 68.0]),
        Fusion::GatedAttention => Some([64.0, 1.0, 5.0, 98.0, 99.0, 14.0]),
        Fusion::Film => None,
    }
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

/// What the finished runs of one setting give.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cell {
    /// Test success, percent.
    pub success: Option<Spread>,
    pub final_return: Option<Spread>,
    pub wall_seconds: Option<Spread>,
    /// The paper's test success, percent.
    pub paper: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub fusion: Fusion,
    pub cells: [Cell; 6],
}

#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub rows: Vec<Row>,
}

impl Table {
    /// Cells from the finished runs (those with `summary.json`); unfinished runs are left out.
    pub fn build(runs: &[&Run]) -> Table {
        let mut fusions: Vec<Fusion> = PAPER_ROWS.to_vec();
        for r in runs {
            if !fusions.contains(&r.setting.fusion) {
                fusions.push(r.setting.fusion);
            }
        }
        fusions.sort_by_key(|f| Fusion::ALL.iter().position(|x| x == f));
        let rows = fusions
            .into_iter()
            .map(|fusion| {
                let paper = paper_success(fusion);
                let cells = std::array::from_fn(|c| {
                    let (exploration, trust_region) = COLUMNS[c];
                    let setting = Setting { fusion, exploration, trust_region };
                    let done: Vec<&&Run> = runs.iter().filter(|r| r.setting == setting && r.summary.is_some()).collect();
                    let of = |f: &dyn Fn(&Run) -> Option<f64>| Spread::of(&done.iter().filter_map(|r| f(r)).collect::<Vec<f64>>());
                    Cell {
                        success: of(&|r| r.summary.as_ref().map(|s| s.test_success_rate)).map(|s| s.scaled(100.0)),
                        final_return: of(&|r| r.final_eval_return()),
                        wall_seconds: of(&|r| r.summary.as_ref().map(|s| s.wall_seconds)),
                        paper: paper.map(|p| p[c]),
                    }
                });
                Row { fusion, cells }
            })
            .collect();
        Table { rows }
    }

    /// The three tables in Markdown.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        out.push_str("Test success (%), mean ± std over seeds (n = finished runs) · the paper's single run:\n\n");
        out.push_str(&self.grid(|c| {
            let paper = c.paper.map_or("—".to_string(), |p| format!("{p:.0}"));
            format!("{} · paper {paper}", fmt_spread(c.success, 1))
        }));
        out.push_str("\nFinal evaluation return (the last evaluation of training), mean ± std over seeds:\n\n");
        out.push_str(&self.grid(|c| fmt_spread(c.final_return, 2)));
        out.push_str("\nWall time per run, mean ± std:\n\n");
        out.push_str(&self.grid(|c| fmt_duration(c.wall_seconds)));
        out
    }

    fn grid(&self, cell: impl Fn(&Cell) -> String) -> String {
        let mut out = String::from("| fusion |");
        for (e, tr) in COLUMNS {
            out.push_str(&format!(" {} |", column_title(e, tr)));
        }
        out.push_str("\n| --- |");
        out.push_str(&" --- |".repeat(COLUMNS.len()));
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

    /// Table I's layout as CSV: a row per (metric, fusion), four fields per column (mean, std,
    /// n, the paper's value); empty where there is nothing.
    pub fn csv(&self, map: &str) -> String {
        let mut out = String::from("map,metric,fusion");
        for (e, tr) in COLUMNS {
            let c = column_slug(e, tr);
            out.push_str(&format!(",{c}_mean,{c}_std,{c}_n,{c}_paper"));
        }
        out.push('\n');
        type Metric = (&'static str, fn(&Cell) -> Option<Spread>, bool);
        let metrics: [Metric; 3] = [
            ("test_success_pct", |c| c.success, true),
            ("final_eval_return", |c| c.final_return, false),
            ("wall_seconds", |c| c.wall_seconds, false),
        ];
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

/// `52.0 ± 3.1 (n=3)`; one seed has no spread: `52.0 (n=1)`; no run: `—`.
pub fn fmt_spread(s: Option<Spread>, decimals: usize) -> String {
    match s {
        None => "—".into(),
        Some(Spread { n, mean, std: Some(sd) }) => format!("{mean:.decimals$} ± {sd:.decimals$} (n={n})"),
        Some(Spread { n, mean, std: None }) => format!("{mean:.decimals$} (n={n})"),
    }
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
mod tests {
    use super::*;
    use crate::report::runs::{EvalRow, RunSummary};

    fn run(fusion: Fusion, exploration: Exploration, trust_region: bool, success: Option<f64>, final_return: f64) -> Run {
        let mut config = navrl::config::Config::default_config();
        config.model.fusion = fusion;
        config.exploration.exploration = exploration;
        config.learner.trust_region = trust_region;
        Run {
            dir: "x".into(),
            name: "x".into(),
            config,
            setting: Setting { fusion, exploration, trust_region },
            summary: success.map(|s| RunSummary { test_success_rate: s, test_mean_return: 0.0, train_episodes: 300, wall_seconds: 60.0 * s }),
            rows: vec![EvalRow { episode: 100, eval_return: -5.0, eval_success: 0.0, policy_entropy: 1.0 }, EvalRow { episode: 200, eval_return: final_return, eval_success: 0.5, policy_entropy: 0.5 }],
        }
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
