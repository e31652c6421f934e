//! What the measured Table I says next to the paper's, as sentences computed from the numbers:
//! which fusion and setting are best, whether the trust region helps (for every exploration
//! run), which cells fall within two standard deviations (over seeds) of the paper's single-run
//! figure, and how much test success the held-out conditions and goals cost.

use navrl::config::Fusion;

use super::stats::Spread;
use super::table::{fusion_title, Column, HeldOut, Table};

/// A measured cell beside the paper's figure (percent).
#[derive(Clone, Copy, Debug)]
struct Pair {
    fusion: Fusion,
    column: Column,
    mean: f64,
    std: Option<f64>,
    n: usize,
    paper: f64,
}

impl Pair {
    fn name(&self) -> String {
        setting_name(self.fusion, self.column)
    }
}

/// `hadamard ε-greedy TRPO`.
fn setting_name(fusion: Fusion, column: Column) -> String {
    format!("{} {}", fusion_title(fusion), column.title())
}

/// Every cell of the table with its fusion and column.
fn cells(t: &Table) -> impl Iterator<Item = (Fusion, Column, &super::table::Cell)> {
    t.rows.iter().flat_map(|row| t.columns.iter().zip(&row.cells).map(move |(&column, c)| (row.fusion, column, c)))
}

fn pairs(t: &Table) -> Vec<Pair> {
    cells(t)
        .filter_map(|(fusion, column, c)| match (c.success, c.paper) {
            (Some(s), Some(paper)) => Some(Pair { fusion, column, mean: s.mean, std: s.std, n: s.n, paper }),
            _ => None,
        })
        .collect()
}

fn argmax<T: Copy>(xs: impl IntoIterator<Item = (T, f64)>) -> Option<(T, f64)> {
    xs.into_iter().fold(None, |best, (k, v)| match best {
        Some((_, b)) if b >= v => best,
        _ => Some((k, v)),
    })
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// Sentences (Markdown list items without the bullet) on the measured table: compared with the
/// paper's where the paper has the cell, on their own where it does not.
pub fn findings(t: &Table) -> Vec<String> {
    const NO_PAPER_CELL: &str = "No finished run of a setting the paper reports, so nothing to compare yet.";
    if cells(t).all(|(_, _, c)| c.success.is_none()) {
        return vec![NO_PAPER_CELL.into()];
    }
    let p = pairs(t);
    let mut out = Vec::new();
    if p.is_empty() {
        out.push("No finished run of a setting the paper reports, so nothing here is compared with the paper.".into());
    } else {
        out.extend(rankings(&p));
    }
    out.extend(best_beyond_the_paper(t));
    out.push(trust_region(t));
    out.extend(against_the_paper(&p));
    out.extend(HeldOut::ALL.into_iter().filter_map(|h| held_out(t, h)));
    out
}

/// How many of the paper's settings were run, and the best fusion and setting here and there.
fn rankings(p: &[Pair]) -> Vec<String> {
    let mut out = Vec::new();
    let (n_lo, n_hi) = (p.iter().map(|x| x.n).min().unwrap_or(0), p.iter().map(|x| x.n).max().unwrap_or(0));
    let seeds = if n_lo == n_hi { format!("{n_lo} seed{}", plural(n_lo)) } else { format!("{n_lo}–{n_hi} seeds") };
    let verb = if p.len() == 1 { "has" } else { "have" };
    out.push(format!("{} of the paper's 18 settings {verb} finished runs here ({seeds} each); the paper reports one run per setting.", p.len()));

    // Fusions, each averaged over the columns measured for it, and the paper over the same columns.
    let mut fusions: Vec<Fusion> = p.iter().map(|x| x.fusion).collect();
    fusions.dedup();
    let mean_of = |f: Fusion, paper: bool| {
        let xs: Vec<f64> = p.iter().filter(|x| x.fusion == f).map(|x| if paper { x.paper } else { x.mean }).collect();
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    match (argmax(fusions.iter().map(|&f| (f, mean_of(f, false)))), argmax(fusions.iter().map(|&f| (f, mean_of(f, true))))) {
        (Some(ours), Some(theirs)) if fusions.len() >= 2 => out.push(format!(
            "Best fusion (mean test success over its measured settings): {} at {:.1}% here; the paper's over the same settings: {} at {:.1}% — {}.",
            fusion_title(ours.0),
            ours.1,
            fusion_title(theirs.0),
            theirs.1,
            if ours.0 == theirs.0 { "agrees" } else { "differs" }
        )),
        (Some(only), _) => out.push(format!("Only {} was run, so fusions are not ranked.", fusion_title(only.0))),
        _ => {}
    }

    if p.len() >= 2 {
        if let (Some(ours), Some(theirs)) = (argmax(p.iter().map(|x| (*x, x.mean))), argmax(p.iter().map(|x| (*x, x.paper)))) {
            let same = ours.0.fusion == theirs.0.fusion && ours.0.column == theirs.0.column;
            out.push(format!(
                "Best setting: {} at {:.1}% here; among the same settings the paper's best is {} at {:.0}% — {}.",
                ours.0.name(),
                ours.1,
                theirs.0.name(),
                theirs.1,
                if same { "agrees" } else { "differs" }
            ));
        }
    }
    out
}

/// The best measured setting, when it is one the paper did not run (it is named above otherwise).
fn best_beyond_the_paper(t: &Table) -> Option<String> {
    let ((fusion, column, paper), mean) = argmax(cells(t).filter_map(|(f, col, c)| c.success.map(|s| ((f, col, c.paper), s.mean))))?;
    paper.is_none().then(|| format!("Best setting overall: {} at {mean:.1}%, a setting the paper did not run.", setting_name(fusion, column)))
}

/// Test success with the trust region minus without, of each fusion × exploration measured
/// both ways, with the paper's difference where it has both cells.
fn trust_region_differences(t: &Table) -> Vec<(f64, Option<f64>)> {
    let at = |row: &super::table::Row, column: Column| t.columns.iter().position(|&c| c == column).and_then(|i| row.cells.get(i).copied());
    let mut out = Vec::new();
    for row in &t.rows {
        for &on in t.columns.iter().filter(|c| c.trust_region) {
            let off = Column { trust_region: false, ..on };
            if let (Some(a), Some(b)) = (at(row, on), at(row, off)) {
                if let (Some(sa), Some(sb)) = (a.success, b.success) {
                    let paper = a.paper.zip(b.paper).map(|(pa, pb)| pa - pb);
                    out.push((sa.mean - sb.mean, paper));
                }
            }
        }
    }
    out
}

fn trust_region(t: &Table) -> String {
    let tr = trust_region_differences(t);
    if tr.is_empty() {
        return "No setting was run both with and without the trust region, so its effect is not measured.".into();
    }
    let n = tr.len();
    let helps = tr.iter().filter(|(d, _)| *d > 0.0).count();
    let mean_diff = tr.iter().map(|(d, _)| d).sum::<f64>() / n as f64;
    let here = format!("The trust region (TRPO) raised test success in {helps} of {n} fusion × exploration pairs here (mean change {mean_diff:+.1} points)");
    let reported: Vec<(f64, f64)> = tr.iter().filter_map(|&(d, pd)| pd.map(|pd| (d, pd))).collect();
    let k = reported.len();
    let paper_helps = reported.iter().filter(|(_, d)| *d > 0.0).count();
    let same_sign = reported.iter().filter(|(d, pd)| (*d > 0.0) == (*pd > 0.0)).count();
    if k == n {
        format!("{here}; in the paper in {paper_helps} of the same {n}; the direction agrees in {same_sign} of {n}.")
    } else if k == 0 {
        format!("{here}; the paper reports none of these pairs.")
    } else {
        format!("{here}; of the {k} the paper reports, it raised it there in {paper_helps}; the direction agrees in {same_sign} of {k}.")
    }
}

/// Which cells agree with the paper's figure, by their spread over seeds or, with one seed, by
/// how far they are.
fn against_the_paper(p: &[Pair]) -> Vec<String> {
    let mut out = Vec::new();
    let spread: Vec<&Pair> = p.iter().filter(|x| x.std.is_some()).collect();
    if !spread.is_empty() {
        let outside: Vec<String> = spread
            .iter()
            .filter(|x| (x.mean - x.paper).abs() > 2.0 * x.std.unwrap_or(0.0))
            .map(|x| format!("{} ({:.1} ± {:.1} vs {:.0})", x.name(), x.mean, x.std.unwrap_or(0.0), x.paper))
            .collect();
        let within = spread.len() - outside.len();
        let verb = if within == 1 { "is" } else { "are" };
        let mut s = format!("{within} of {} cell{} with at least two seeds {verb} within ±2 std of the paper's figure", spread.len(), plural(spread.len()));
        if outside.is_empty() {
            s.push('.');
        } else {
            s.push_str(&format!("; outside: {}.", outside.join(", ")));
        }
        out.push(s);
    }
    let single: Vec<&Pair> = p.iter().filter(|x| x.std.is_none()).collect();
    if let Some((worst, _)) = argmax(single.iter().map(|x| (**x, (x.mean - x.paper).abs()))) {
        let mad = single.iter().map(|x| (x.mean - x.paper).abs()).sum::<f64>() / single.len() as f64;
        out.push(format!(
            "{} {} a single seed, so there is no spread to judge {} by: {} from the paper by {mad:.1} points on average, most in {} ({:.1} vs {:.0}).",
            single.len(),
            if single.len() == 1 { "cell has" } else { "cells have" },
            if single.len() == 1 { "it" } else { "them" },
            if single.len() == 1 { "it differs" } else { "they differ" },
            worst.name(),
            worst.mean,
            worst.paper
        ));
    }
    out
}

/// `12.0 ± 3.0 points (n=2)`.
fn fmt_points(s: Spread) -> String {
    match s.std {
        Some(sd) => format!("{:.1} ± {sd:.1} points (n={})", s.mean, s.n),
        None => format!("{:.1} points (n={})", s.mean, s.n),
    }
}

/// Test success on a held-out split against training's conditions and goals, over all finished
/// runs tested on both, and the setting that loses least.
fn held_out(t: &Table, h: HeldOut) -> Option<String> {
    let gap = h.gap(t)?;
    let change = gap.seen - gap.unseen;
    let how = if change >= 0.0 { format!("a drop of {change:.1} points") } else { format!("a rise of {:.1} points", -change) };
    let mut s = format!(
        "Test success on {} averages {:.1}% against {:.1}% on training's conditions and goals over the {} finished run{} tested on both ({how})",
        h.title(),
        gap.unseen,
        gap.seen,
        gap.runs,
        plural(gap.runs)
    );
    let drops: Vec<((Fusion, Column, Spread), f64)> = cells(t).filter_map(|(f, col, c)| h.cell(c).drop.map(|d| ((f, col, d), -d.mean))).collect();
    // The smallest drop is the largest negated drop; with one setting there is nothing to single out.
    if drops.len() >= 2 {
        if let Some(((fusion, column, d), _)) = argmax(drops) {
            s.push_str(&format!("; the smallest drop is {}'s, {}", setting_name(fusion, column), fmt_points(d)));
        }
    }
    if let Some((seen, unseen)) = gap.chance {
        s.push_str(&format!("; a uniformly random policy scores {unseen:.1}% on the same episodes of {} and {seen:.1}% on training's", h.title()));
    }
    s.push('.');
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::stats::Spread;
    use crate::report::runs::{Run, SplitSummary};
    use crate::report::table::tests::run;
    use crate::report::table::{Cell, Row, PAPER_COLUMNS};
    use navrl::config::Exploration;

    fn paper_table(rows: Vec<Row>) -> Table {
        Table { columns: PAPER_COLUMNS.to_vec(), rows, ..Default::default() }
    }

    fn cell(mean: f64, std: Option<f64>, n: usize, paper: f64) -> Cell {
        Cell { success: Some(Spread { n, mean, std }), paper: Some(paper), ..Default::default() }
    }

    #[test]
    fn sentences_follow_the_numbers() {
        let none = |paper: f64| Cell { paper: Some(paper), ..Default::default() };
        // concat: TRPO 50 ± 5 vs paper 38 (outside: |12| > 10), no TRPO 40 ± 20 vs 62 (within).
        let concat = Row { fusion: Fusion::Concat, cells: vec![cell(50.0, Some(5.0), 3, 38.0), cell(40.0, Some(20.0), 3, 62.0), none(47.0), none(66.0), none(65.0), none(43.0)] };
        // hadamard: TRPO 90 vs paper 80, no TRPO 70 vs 63: a single seed each.
        let hadamard = Row { fusion: Fusion::Hadamard, cells: vec![cell(90.0, None, 1, 80.0), cell(70.0, None, 1, 63.0), none(85.0), none(4.0), none(94.0), none(68.0)] };
        let t = paper_table(vec![concat, hadamard]);
        let f = findings(&t);
        assert!(f[0].starts_with("4 of the paper's 18 settings have finished runs here (1–3 seeds each)"), "{}", f[0]);
        // Means: concat 45 vs hadamard 80 here; paper 50 vs 71.5: hadamard both.
        assert_eq!(f[1], "Best fusion (mean test success over its measured settings): hadamard at 80.0% here; the paper's over the same settings: hadamard at 71.5% — agrees.");
        assert_eq!(f[2], "Best setting: hadamard ε-greedy TRPO at 90.0% here; among the same settings the paper's best is hadamard ε-greedy TRPO at 80% — agrees.");
        // Differences: concat +10 (paper −24), hadamard +20 (paper +17).
        assert_eq!(f[3], "The trust region (TRPO) raised test success in 2 of 2 fusion × exploration pairs here (mean change +15.0 points); in the paper in 1 of the same 2; the direction agrees in 1 of 2.");
        assert_eq!(f[4], "1 of 2 cells with at least two seeds is within ±2 std of the paper's figure; outside: concat ε-greedy TRPO (50.0 ± 5.0 vs 38).");
        // |90 − 80| = 10, |70 − 63| = 7: mean 8.5.
        assert_eq!(f[5], "2 cells have a single seed, so there is no spread to judge them by: they differ from the paper by 8.5 points on average, most in hadamard ε-greedy TRPO (90.0 vs 80).");
        assert_eq!(f.len(), 6);
    }

    #[test]
    fn an_empty_or_single_fusion_table_says_so() {
        assert!(findings(&paper_table(vec![]))[0].starts_with("No finished run"));
        let none = Cell::default();
        let t = paper_table(vec![Row { fusion: Fusion::GatedAttention, cells: vec![none, none, none, none, cell(97.0, None, 1, 99.0), none] }]);
        let f = findings(&t);
        assert_eq!(f[0], "1 of the paper's 18 settings has finished runs here (1 seed each); the paper reports one run per setting.");
        assert_eq!(f[1], "Only gated attention was run, so fusions are not ranked.");
        assert!(f[2].starts_with("No setting was run both with and without"), "{}", f[2]);
        assert_eq!(f[3], "1 cell has a single seed, so there is no spread to judge it by: it differs from the paper by 2.0 points on average, most in gated attention ε-categorical TRPO (97.0 vs 99).");
    }

    /// The runs behind the pinned findings: every paper setting, two or three seeds.
    fn paper_grid_runs() -> Vec<Run> {
        let mut runs = Vec::new();
        let mut k = 0.0;
        for f in [Fusion::Concat, Fusion::Hadamard, Fusion::GatedAttention] {
            for c in PAPER_COLUMNS {
                for seed in 0..3 {
                    k += 1.0;
                    if seed == 2 && (k as i64) % 3 == 0 {
                        continue;
                    }
                    runs.push(run(f, c.exploration, c.trust_region, Some(((k * 0.137) % 1.0) + 0.011 * seed as f64), k * 0.5 - 3.0));
                }
            }
        }
        runs
    }

    #[test]
    fn the_papers_grid_keeps_its_findings_to_the_byte() {
        // Written by the findings code before columns followed the runs.
        let runs = paper_grid_runs();
        assert_eq!(findings(&Table::build(&runs.iter().collect::<Vec<&Run>>())).join("\n"), include_str!("testdata/paper_grid_findings.txt"));
        let one: Vec<&Run> = runs.iter().step_by(3).collect();
        assert_eq!(findings(&Table::build(&one)).join("\n"), include_str!("testdata/paper_grid_findings_one_seed.txt"));
    }

    #[test]
    fn explorations_beyond_the_papers_are_ranked_and_trust_region_compared() {
        // hadamard: categorical 60 / 50 (paper 85 / 4), adaptive 95 / 70 (no paper figure).
        let mut runs = vec![
            run(Fusion::Hadamard, Exploration::Categorical, true, Some(0.6), 0.0),
            run(Fusion::Hadamard, Exploration::Categorical, false, Some(0.5), 0.0),
            run(Fusion::Hadamard, Exploration::Adaptive, true, Some(0.95), 0.0),
            run(Fusion::Hadamard, Exploration::Adaptive, false, Some(0.7), 0.0),
        ];
        let t = Table::build(&runs.iter().collect::<Vec<&Run>>());
        let f = findings(&t);
        assert_eq!(f[0], "2 of the paper's 18 settings have finished runs here (1 seed each); the paper reports one run per setting.");
        assert_eq!(f[1], "Only hadamard was run, so fusions are not ranked.");
        assert_eq!(f[2], "Best setting: hadamard categorical TRPO at 60.0% here; among the same settings the paper's best is hadamard categorical TRPO at 85% — agrees.");
        assert_eq!(f[3], "Best setting overall: hadamard adaptive ε TRPO at 95.0%, a setting the paper did not run.");
        // Differences: categorical +10 (paper +81), adaptive +25.
        assert_eq!(f[4], "The trust region (TRPO) raised test success in 2 of 2 fusion × exploration pairs here (mean change +17.5 points); of the 1 the paper reports, it raised it there in 1; the direction agrees in 1 of 1.");
        assert!(f[5].starts_with("2 cells have a single seed"), "{}", f[5]);
        assert_eq!(f.len(), 6, "{f:#?}");

        // Adaptive alone: nothing to hold against the paper, but the trust region is still compared.
        runs.drain(..2);
        let f = findings(&Table::build(&runs.iter().collect::<Vec<&Run>>()));
        assert_eq!(
            f,
            [
                "No finished run of a setting the paper reports, so nothing here is compared with the paper.",
                "Best setting overall: hadamard adaptive ε TRPO at 95.0%, a setting the paper did not run.",
                "The trust region (TRPO) raised test success in 1 of 1 fusion × exploration pairs here (mean change +25.0 points); the paper reports none of these pairs.",
            ]
        );
    }

    #[test]
    fn held_out_splits_are_compared_with_the_main_test() {
        let split = |success_rate: f64| Some(SplitSummary { success_rate, ..Default::default() });
        let with = |mut r: Run, conditions: f64, goals: Option<f64>| {
            if let Some(s) = r.summary.as_mut() {
                s.test_unseen_conditions = split(conditions);
                s.test_unseen_goals = goals.and_then(split);
            }
            r
        };
        let runs = [
            // Drops: hadamard adaptive TRPO 30 and 20 (25 ± 7.1), categorical TRPO 10.
            with(run(Fusion::Hadamard, Exploration::Adaptive, true, Some(0.8), 0.0), 0.5, None),
            with(run(Fusion::Hadamard, Exploration::Adaptive, true, Some(0.5), 0.0), 0.3, Some(0.6)),
            with(run(Fusion::Hadamard, Exploration::Categorical, true, Some(0.6), 0.0), 0.5, None),
        ];
        let f = findings(&Table::build(&runs.iter().collect::<Vec<&Run>>()));
        // Seen (80 + 50 + 60) / 3 = 63.3, unseen (50 + 30 + 50) / 3 = 43.3.
        assert_eq!(
            f[f.len() - 2],
            "Test success on unseen conditions averages 43.3% against 63.3% on training's conditions and goals over the 3 finished runs tested on both (a drop of 20.0 points); the smallest drop is hadamard categorical TRPO's, 10.0 points (n=1)."
        );
        // One run on unseen goals, which did better there: no setting to single out.
        assert_eq!(f[f.len() - 1], "Test success on unseen goals averages 60.0% against 50.0% on training's conditions and goals over the 1 finished run tested on both (a rise of 10.0 points).");
        // Chance stated by the summaries: said beside the figures it is to be read against.
        let mut chance = runs.clone();
        for (r, (seen, unseen)) in chance.iter_mut().zip([(0.1, 0.05), (0.2, 0.15), (0.3, 0.1)]) {
            let s = r.summary.as_mut().unwrap();
            s.test_chance_success_rate = Some(seen);
            s.test_unseen_conditions.as_mut().unwrap().chance_success_rate = Some(unseen);
        }
        let f = findings(&Table::build(&chance.iter().collect::<Vec<&Run>>()));
        assert!(f[f.len() - 2].ends_with("10.0 points (n=1); a uniformly random policy scores 10.0% on the same episodes of unseen conditions and 20.0% on training's."), "{}", f[f.len() - 2]);
        assert!(f[f.len() - 1].ends_with("(a rise of 10.0 points)."), "no chance stated on unseen goals: {}", f[f.len() - 1]);
        let plain = [run(Fusion::Hadamard, Exploration::Adaptive, true, Some(0.8), 0.0)];
        assert!(!findings(&Table::build(&plain.iter().collect::<Vec<&Run>>())).iter().any(|s| s.contains("unseen")));
    }
}
