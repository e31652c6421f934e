//! What the measured Table I says next to the paper's, as sentences computed from the numbers:
//! which fusion and setting are best, whether the trust region helps, and which cells fall
//! within two standard deviations (over seeds) of the paper's single-run figure.

use navrl::config::Fusion;

use super::table::{column_title, fusion_title, Table, COLUMNS};

/// A measured cell beside the paper's figure (percent).
#[derive(Clone, Copy, Debug)]
struct Pair {
    fusion: Fusion,
    column: usize,
    mean: f64,
    std: Option<f64>,
    n: usize,
    paper: f64,
}

impl Pair {
    fn name(&self) -> String {
        let (e, tr) = COLUMNS[self.column];
        format!("{} {}", fusion_title(self.fusion), column_title(e, tr))
    }
}

fn pairs(t: &Table) -> Vec<Pair> {
    let mut out = Vec::new();
    for row in &t.rows {
        for (column, c) in row.cells.iter().enumerate() {
            if let (Some(s), Some(paper)) = (c.success, c.paper) {
                out.push(Pair { fusion: row.fusion, column, mean: s.mean, std: s.std, n: s.n, paper });
            }
        }
    }
    out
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

/// Sentences (Markdown list items without the bullet) comparing the measured table with the
/// paper's. Only cells the paper has and that have finished runs are compared.
pub fn findings(t: &Table) -> Vec<String> {
    let p = pairs(t);
    if p.is_empty() {
        return vec!["No finished run of a setting the paper reports, so nothing to compare yet.".into()];
    }
    let mut out = Vec::new();
    let (n_lo, n_hi) = (p.iter().map(|x| x.n).min().unwrap_or(0), p.iter().map(|x| x.n).max().unwrap_or(0));
    let seeds = if n_lo == n_hi { format!("{n_lo} seed{}", plural(n_lo)) } else { format!("{n_lo}–{n_hi} seeds") };
    let verb = if p.len() == 1 { "has" } else { "have" };
    out.push(format!("{} of the paper's 18 settings {verb} finished runs here ({seeds} each); the paper reports one run per setting.", p.len()));

    // Fusions, each averaged over the columns measured for it, and the paper over the same columns.
    let fusions: Vec<Fusion> = {
        let mut f: Vec<Fusion> = p.iter().map(|x| x.fusion).collect();
        f.dedup();
        f
    };
    if fusions.len() >= 2 {
        let mean_of = |f: Fusion, paper: bool| {
            let xs: Vec<f64> = p.iter().filter(|x| x.fusion == f).map(|x| if paper { x.paper } else { x.mean }).collect();
            xs.iter().sum::<f64>() / xs.len() as f64
        };
        let ours = argmax(fusions.iter().map(|&f| (f, mean_of(f, false)))).expect("two fusions");
        let theirs = argmax(fusions.iter().map(|&f| (f, mean_of(f, true)))).expect("two fusions");
        out.push(format!(
            "Best fusion (mean test success over its measured settings): {} at {:.1}% here; the paper's over the same settings: {} at {:.1}% — {}.",
            fusion_title(ours.0),
            ours.1,
            fusion_title(theirs.0),
            theirs.1,
            if ours.0 == theirs.0 { "agrees" } else { "differs" }
        ));
    } else {
        out.push(format!("Only {} was run, so fusions are not ranked.", fusion_title(fusions[0])));
    }

    if p.len() >= 2 {
        let ours = argmax(p.iter().map(|x| (*x, x.mean))).expect("non-empty");
        let theirs = argmax(p.iter().map(|x| (*x, x.paper))).expect("non-empty");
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

    // The trust region: pairs of columns (TRPO, no TRPO) with the same exploration, measured both ways.
    let mut tr = Vec::new();
    for &f in &fusions {
        for c in (0..COLUMNS.len()).step_by(2) {
            let find = |col: usize| p.iter().find(|x| x.fusion == f && x.column == col);
            if let (Some(on), Some(off)) = (find(c), find(c + 1)) {
                tr.push((on.mean - off.mean, on.paper - off.paper));
            }
        }
    }
    if tr.is_empty() {
        out.push("No setting was run both with and without the trust region, so its effect is not measured.".into());
    } else {
        let helps = tr.iter().filter(|(d, _)| *d > 0.0).count();
        let paper_helps = tr.iter().filter(|(_, d)| *d > 0.0).count();
        let same_sign = tr.iter().filter(|(d, pd)| (*d > 0.0) == (*pd > 0.0)).count();
        let mean_diff = tr.iter().map(|(d, _)| d).sum::<f64>() / tr.len() as f64;
        out.push(format!(
            "The trust region (TRPO) raised test success in {helps} of {n} fusion × exploration pairs here (mean change {mean_diff:+.1} points); in the paper in {paper_helps} of the same {n}; the direction agrees in {same_sign} of {n}.",
            n = tr.len()
        ));
    }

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
    if !single.is_empty() {
        let mad = single.iter().map(|x| (x.mean - x.paper).abs()).sum::<f64>() / single.len() as f64;
        let worst = argmax(single.iter().map(|x| (**x, (x.mean - x.paper).abs()))).expect("non-empty");
        out.push(format!(
            "{} {} a single seed, so there is no spread to judge {} by: {} from the paper by {mad:.1} points on average, most in {} ({:.1} vs {:.0}).",
            single.len(),
            if single.len() == 1 { "cell has" } else { "cells have" },
            if single.len() == 1 { "it" } else { "them" },
            if single.len() == 1 { "it differs" } else { "they differ" },
            worst.0.name(),
            worst.0.mean,
            worst.0.paper
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::stats::Spread;
    use crate::report::table::{Cell, Row};

    fn cell(mean: f64, std: Option<f64>, n: usize, paper: f64) -> Cell {
        Cell { success: Some(Spread { n, mean, std }), paper: Some(paper), ..Default::default() }
    }

    #[test]
    fn sentences_follow_the_numbers() {
        let none = |paper: f64| Cell { paper: Some(paper), ..Default::default() };
        // concat: TRPO 50 ± 5 vs paper 38 (outside: |12| > 10), no TRPO 40 ± 20 vs 62 (within).
        let concat = Row { fusion: Fusion::Concat, cells: [cell(50.0, Some(5.0), 3, 38.0), cell(40.0, Some(20.0), 3, 62.0), none(47.0), none(66.0), none(65.0), none(43.0)] };
        // hadamard: TRPO 90 vs paper 80, no TRPO 70 vs 63: a single seed each.
        let hadamard = Row { fusion: Fusion::Hadamard, cells: [cell(90.0, None, 1, 80.0), cell(70.0, None, 1, 63.0), none(85.0), none(4.0), none(94.0), none(68.0)] };
        let t = Table { rows: vec![concat, hadamard] };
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
        assert!(findings(&Table { rows: vec![] })[0].starts_with("No finished run"));
        let none = Cell::default();
        let t = Table { rows: vec![Row { fusion: Fusion::GatedAttention, cells: [none, none, none, none, cell(97.0, None, 1, 99.0), none] }] };
        let f = findings(&t);
        assert_eq!(f[0], "1 of the paper's 18 settings has finished runs here (1 seed each); the paper reports one run per setting.");
        assert_eq!(f[1], "Only gated attention was run, so fusions are not ranked.");
        assert!(f[2].starts_with("No setting was run both with and without"), "{}", f[2]);
        assert_eq!(f[3], "1 cell has a single seed, so there is no spread to judge it by: it differs from the paper by 2.0 points on average, most in gated attention ε-categorical TRPO (97.0 vs 99).");
    }
}
