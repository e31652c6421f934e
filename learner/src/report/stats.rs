//! Mean and spread over seeds: of a cell of Table I, and of a learning curve point by point.

use std::collections::BTreeMap;

/// Mean and sample standard deviation (n − 1) of the finite values of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub n: usize,
    pub mean: f64,
    /// `None` below two values: one seed says nothing about the spread.
    pub std: Option<f64>,
}

impl Spread {
    /// `None` when no value is finite.
    pub fn of(values: &[f64]) -> Option<Spread> {
        let xs: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if xs.is_empty() {
            return None;
        }
        let n = xs.len();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let std = (n >= 2).then(|| (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
        Some(Spread { n, mean, std })
    }

    /// The same spread with every value multiplied by `k` (fractions to percent).
    pub fn scaled(self, k: f64) -> Spread {
        Spread { n: self.n, mean: self.mean * k, std: self.std.map(|s| s * k.abs()) }
    }
}

/// One point of a curve averaged over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    pub x: f64,
    pub mean: f64,
    /// Zero with one seed, so the band collapses onto the line.
    pub std: f64,
    pub n: usize,
}

/// Averages curves given as (training episode, value) pairs over runs, at every episode where at
/// least one run has a finite value (runs evaluated on the same schedule line up exactly).
pub fn mean_curve(runs: &[Vec<(u64, f64)>]) -> Vec<CurvePoint> {
    let mut at: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for run in runs {
        for &(x, y) in run {
            at.entry(x).or_default().push(y);
        }
    }
    at.into_iter()
        .filter_map(|(x, ys)| Spread::of(&ys).map(|s| CurvePoint { x: x as f64, mean: s.mean, std: s.std.unwrap_or(0.0), n: s.n }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_and_sample_std_by_hand() {
        // mean 4, squared deviations 4 + 0 + 4 = 8, / (3 - 1) = 4, sqrt = 2.
        let s = Spread::of(&[2.0, 4.0, 6.0]).unwrap();
        assert_eq!((s.n, s.mean, s.std), (3, 4.0, Some(2.0)));
        let one = Spread::of(&[0.38]).unwrap();
        assert_eq!((one.n, one.mean, one.std), (1, 0.38, None));
        assert_eq!(Spread::of(&[]), None);
        assert_eq!(Spread::of(&[f64::NAN]), None);
        let p = Spread::of(&[0.5, f64::NAN, 0.7]).unwrap().scaled(100.0);
        assert_eq!(p.n, 2);
        assert!((p.mean - 60.0).abs() < 1e-9);
        // deviations ±10 points: (100 + 100) / 1 = 200, sqrt = 14.142…
        assert!((p.std.unwrap() - 200f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn curves_line_up_by_episode() {
        let a = vec![(100, 1.0), (200, 3.0)];
        let b = vec![(100, 3.0), (200, 5.0), (300, 7.0)];
        let c = mean_curve(&[a, b]);
        let got: Vec<(f64, f64, usize)> = c.iter().map(|p| (p.x, p.mean, p.n)).collect();
        assert_eq!(got, vec![(100.0, 2.0, 2), (200.0, 4.0, 2), (300.0, 7.0, 1)]);
        // Two values 1 and 3: sample std sqrt(((−1)² + 1²) / 1) = sqrt 2.
        assert!((c[0].std - 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(c[2].std, 0.0);
    }
}
