//! Transforms of the network's input (`[augment]`): random shift with edge replication (DrQ,
//! RAD) and photometric jitter (brightness, contrast, gamma, sensor noise), on one pooled view
//! of values in [0, 1] at a time.
//!
//! A [`Transform`] is drawn once per trajectory and view stream and applied to every view of
//! that stream in the trajectory, its bootstrap row included: Retrace chains values along the
//! trajectory, and a target that mixed two framings of the scene would be the value of neither.
//! The goal stream draws its own transform: the goal picture is a separate camera shot (under a
//! condition of its own with `env.goal_condition = "random"`). Noise is drawn per view, like a
//! sensor's.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use navrl::config::AugmentConfig;

/// The strengths of the transforms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strengths {
    pub shift_px: u32,
    pub brightness: f32,
    pub contrast: f32,
    pub gamma: f32,
    pub noise_std: f32,
}

impl Strengths {
    pub fn of(cfg: &AugmentConfig) -> Strengths {
        Strengths { shift_px: cfg.shift_px, brightness: cfg.brightness as f32, contrast: cfg.contrast as f32, gamma: cfg.gamma as f32, noise_std: cfg.noise_std as f32 }
    }

    /// Whether some transform changes a view.
    pub fn any(&self) -> bool {
        self.shift_px > 0 || self.brightness > 0.0 || self.contrast > 0.0 || self.gamma > 0.0 || self.noise_std > 0.0
    }
}

/// One drawn transform: the same for every view it is applied to, but for the noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Crop offset in the padded view, each in `0..=2 * pad`; `pad` is the identity.
    pub dy: u32,
    pub dx: u32,
    pub pad: u32,
    /// Added to every value.
    pub brightness: f32,
    /// Factor on each value's distance from the view's mean.
    pub contrast: f32,
    /// Power every value is raised to.
    pub gamma: f32,
    pub noise_std: f32,
}

impl Transform {
    /// The transform that changes nothing.
    pub const IDENTITY: Transform = Transform { dy: 0, dx: 0, pad: 0, brightness: 0.0, contrast: 1.0, gamma: 1.0, noise_std: 0.0 };

    /// Draws a transform of strengths `s`; a strength of 0 draws nothing and leaves its part
    /// the identity.
    pub fn draw(s: &Strengths, rng: &mut ChaCha8Rng) -> Transform {
        let mut t = Transform { pad: s.shift_px, dy: s.shift_px, dx: s.shift_px, noise_std: s.noise_std, ..Transform::IDENTITY };
        if s.shift_px > 0 {
            t.dy = rng.random_range(0..=2 * s.shift_px);
            t.dx = rng.random_range(0..=2 * s.shift_px);
        }
        if s.brightness > 0.0 {
            t.brightness = rng.random_range(-s.brightness..=s.brightness);
        }
        if s.contrast > 0.0 {
            t.contrast = rng.random_range(1.0 - s.contrast..=1.0 + s.contrast);
        }
        if s.gamma > 0.0 {
            t.gamma = rng.random_range(-s.gamma..=s.gamma).exp();
        }
        t
    }

    /// Writes the transformed `input` (`h x w` values in [0, 1]) into `out`; `rng` draws the
    /// noise. The result is clipped to [0, 1].
    pub fn apply(&self, h: usize, w: usize, input: &[f32], out: &mut [f32], rng: &mut ChaCha8Rng) {
        assert_eq!((input.len(), out.len()), (h * w, h * w), "one h x w view in and out");
        shift(h, w, self.pad, self.dy, self.dx, input, out);
        if self.contrast != 1.0 {
            let mean = out.iter().map(|&v| v as f64).sum::<f64>() as f32 / out.len().max(1) as f32;
            out.iter_mut().for_each(|v| *v = mean + self.contrast * (*v - mean));
        }
        if self.brightness != 0.0 {
            out.iter_mut().for_each(|v| *v += self.brightness);
        }
        if self.gamma != 1.0 {
            // The power of a value outside [0, 1] would leave the range or be undefined.
            out.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0).powf(self.gamma));
        }
        if self.noise_std > 0.0 {
            let normal = Normal::new(0.0f32, self.noise_std).expect("a finite, non-negative std");
            out.iter_mut().for_each(|v| *v += normal.sample(rng));
        }
        out.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
    }
}

/// Pad-and-crop: `out` is the `h x w` window at (`dy`, `dx`) of `input` padded by `pad` on every
/// side with its edge values repeated.
pub fn shift(h: usize, w: usize, pad: u32, dy: u32, dx: u32, input: &[f32], out: &mut [f32]) {
    let (pad, dy, dx) = (pad as isize, dy as isize, dx as isize);
    for y in 0..h {
        let sy = (y as isize + dy - pad).clamp(0, h as isize - 1) as usize;
        let src = &input[sy * w..(sy + 1) * w];
        let dst = &mut out[y * w..(y + 1) * w];
        for (x, o) in dst.iter_mut().enumerate() {
            *o = src[(x as isize + dx - pad).clamp(0, w as isize - 1) as usize];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ramp(h: usize, w: usize) -> Vec<f32> {
        (0..h * w).map(|i| i as f32 / (h * w) as f32).collect()
    }

    fn all(shift_px: u32, k: f32) -> Strengths {
        Strengths { shift_px, brightness: 0.2 * k, contrast: 0.3 * k, gamma: 0.4 * k, noise_std: 0.05 * k }
    }

    #[test]
    fn a_shift_repeats_the_edge_by_hand() {
        // 2x3 view, padded by 1, cropped at (2, 0): one row down, one column left.
        let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut out = [0.0; 6];
        shift(2, 3, 1, 2, 0, &x, &mut out);
        assert_eq!(out, [4.0, 4.0, 5.0, 4.0, 4.0, 5.0]);
        shift(2, 3, 1, 0, 2, &x, &mut out);
        assert_eq!(out, [2.0, 3.0, 3.0, 2.0, 3.0, 3.0]);
        // The centre of the padded view is the view.
        shift(2, 3, 1, 1, 1, &x, &mut out);
        assert_eq!(out, x);
    }

    #[test]
    fn zero_strength_is_the_identity() {
        let (h, w) = (5, 7);
        let x = ramp(h, w);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let t = Transform::draw(&all(0, 0.0), &mut rng);
        assert_eq!(t, Transform::IDENTITY);
        let mut out = vec![9.0; h * w];
        t.apply(h, w, &x, &mut out, &mut rng);
        assert_eq!(out, x, "bit for bit");
    }

    #[test]
    fn transforms_keep_the_shape_and_the_range_and_follow_the_seed() {
        let (h, w) = (6, 9);
        // A view that uses the whole range, the edges included.
        let x: Vec<f32> = (0..h * w).map(|i| if i % 5 == 0 { 0.0 } else if i % 7 == 0 { 1.0 } else { i as f32 / (h * w) as f32 }).collect();
        let run = |seed: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let t = Transform::draw(&all(2, 1.0), &mut rng);
            let mut out = vec![0.0; h * w];
            t.apply(h, w, &x, &mut out, &mut rng);
            (t, out)
        };
        let (t, a) = run(3);
        assert_eq!(a.len(), h * w);
        assert!(a.iter().all(|v| (0.0..=1.0).contains(v)), "{a:?}");
        assert!(t.dy <= 4 && t.dx <= 4 && t.brightness.abs() <= 0.2 && (0.7..=1.3).contains(&t.contrast), "{t:?}");
        assert!((-0.4f32.exp()..=0.4f32.exp()).contains(&t.gamma), "{t:?}");
        assert_eq!(run(3), (t, a.clone()), "the same seed, the same transform and view");
        assert_ne!(run(4).1, a, "another seed, another view");
        assert_ne!(a, x, "the view changed");
    }

    #[test]
    fn each_photometric_part_does_what_it_says() {
        let (h, w) = (1, 4);
        let x = [0.1, 0.3, 0.5, 0.7];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut out = [0.0; 4];
        let t = |f: fn(&mut Transform)| {
            let mut t = Transform::IDENTITY;
            f(&mut t);
            t
        };
        t(|t| t.brightness = 0.25).apply(h, w, &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.35, 0.55, 0.75, 0.95]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        // Mean 0.4; distances -0.3, -0.1, 0.1, 0.3 doubled.
        t(|t| t.contrast = 2.0).apply(h, w, &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.0, 0.2, 0.6, 1.0]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        t(|t| t.gamma = 2.0).apply(h, w, &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.01, 0.09, 0.25, 0.49]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        // Noise: zero mean, the stated spread, over many values.
        let n = 20_000;
        let grey = vec![0.5; n];
        let mut noisy = vec![0.0; n];
        t(|t| t.noise_std = 0.05).apply(1, n, &grey, &mut noisy, &mut rng);
        let mean = noisy.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let sd = (noisy.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        // Standard error of the mean 0.05 / sqrt(20000) = 0.00035: 0.002 is over five of them.
        assert!((mean - 0.5).abs() < 0.002 && (sd - 0.05).abs() < 0.002, "mean {mean}, sd {sd}");
    }
}
