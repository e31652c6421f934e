//! Transforms of the network's input (`[augment]`): random shift with edge replication (DrQ,
//! RAD), haze graded by each row's distance on the road (the scattering model of fog), and
//! photometric jitter (brightness, contrast, gamma, sensor noise), on one pooled view of values
//! in [0, 1] at a time.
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
use navrl::model::input::InputShape;
use navrl::render::RenderSettings;

/// The strengths of the transforms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strengths {
    pub shift_px: u32,
    pub brightness: f32,
    pub contrast: f32,
    pub gamma: f32,
    pub noise_std: f32,
    /// The range of the haze's distance, metres (`haze_min_m` 0: no haze).
    pub haze_min_m: f32,
    pub haze_max_m: f32,
}

/// The grey the haze blends toward is drawn from this range (the renderer's fog greys lie in
/// it: 0.78–0.80 before the condition's light dims them).
pub const HAZE_GREY: (f32, f32) = (0.5, 0.9);
/// The distance haze assumes where the road gives none (at and above the horizon: walls, trees,
/// sky), metres.
pub const HAZE_FAR_M: f32 = 60.0;

impl Strengths {
    pub fn of(cfg: &AugmentConfig) -> Strengths {
        Strengths {
            shift_px: cfg.shift_px,
            brightness: cfg.brightness as f32,
            contrast: cfg.contrast as f32,
            gamma: cfg.gamma as f32,
            noise_std: cfg.noise_std as f32,
            haze_min_m: cfg.haze_min_m as f32,
            haze_max_m: cfg.haze_max_m as f32,
        }
    }
}

/// The distance haze takes for each row of a pooled view of `shape` seen by the camera of
/// `render`: the road's distance at the centre of the row's block of pixels, [`HAZE_FAR_M`] at
/// most and where the road gives none.
pub fn row_distances(render: &RenderSettings, shape: InputShape) -> Vec<f32> {
    let ds = shape.downsample as f32;
    (0..shape.net_height()).map(|y| render.ground_distance_m((y as f32 + 0.5) * ds).map_or(HAZE_FAR_M, |d| d.min(HAZE_FAR_M))).collect()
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
    /// Distance of the haze, metres: a row `d` metres away keeps `exp(-d / haze_distance_m)` of
    /// its light (infinite: no haze).
    pub haze_distance_m: f32,
    /// The grey the haze blends toward.
    pub haze_grey: f32,
}

impl Transform {
    /// The transform that changes nothing.
    pub const IDENTITY: Transform = Transform { dy: 0, dx: 0, pad: 0, brightness: 0.0, contrast: 1.0, gamma: 1.0, noise_std: 0.0, haze_distance_m: f32::INFINITY, haze_grey: 0.0 };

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
        if s.haze_min_m > 0.0 {
            // Log-uniform: fog of 20 m is as far from 40 m as 100 m is from 200 m.
            t.haze_distance_m = rng.random_range(s.haze_min_m.ln()..=s.haze_max_m.ln()).exp();
            t.haze_grey = rng.random_range(HAZE_GREY.0..=HAZE_GREY.1);
        }
        t
    }

    /// Writes the transformed `input` (`h x w` values in [0, 1]) into `out`; `rng` draws the
    /// noise, `distances` holds each row's distance for the haze ([`row_distances`]; unread
    /// without haze). The result is clipped to [0, 1].
    pub fn apply(&self, h: usize, w: usize, distances: &[f32], input: &[f32], out: &mut [f32], rng: &mut ChaCha8Rng) {
        assert_eq!((input.len(), out.len()), (h * w, h * w), "one h x w view in and out");
        shift(h, w, self.pad, self.dy, self.dx, input, out);
        if self.haze_distance_m.is_finite() {
            assert_eq!(distances.len(), h, "one distance per row");
            // The scene is hazed before the camera frames it: a row takes the distance of the
            // row it was cropped from.
            for (y, row) in out.chunks_exact_mut(w).enumerate() {
                let keep = (-distances[source(y, self.dy, self.pad, h)] / self.haze_distance_m).exp();
                let add = self.haze_grey * (1.0 - keep);
                row.iter_mut().for_each(|v| *v = *v * keep + add);
            }
        }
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
    for y in 0..h {
        let sy = source(y, dy, pad, h);
        let src = &input[sy * w..(sy + 1) * w];
        let dst = &mut out[y * w..(y + 1) * w];
        for (x, o) in dst.iter_mut().enumerate() {
            *o = src[source(x, dx, pad, w)];
        }
    }
}

/// The row (or column) of `n` that a shift by `d` of a view padded by `pad` puts at `i`: the
/// edge's where the crop reaches into the padding.
fn source(i: usize, d: u32, pad: u32, n: usize) -> usize {
    (i as isize + d as isize - pad as isize).clamp(0, n as isize - 1) as usize
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ramp(h: usize, w: usize) -> Vec<f32> {
        (0..h * w).map(|i| i as f32 / (h * w) as f32).collect()
    }

    fn all(shift_px: u32, k: f32) -> Strengths {
        Strengths { shift_px, brightness: 0.2 * k, contrast: 0.3 * k, gamma: 0.4 * k, noise_std: 0.05 * k, haze_min_m: 20.0 * k, haze_max_m: 200.0 }
    }

    /// Rows from 60 m at the top to 3 m at the bottom.
    fn distances(h: usize) -> Vec<f32> {
        (0..h).map(|y| 60.0 - 57.0 * y as f32 / (h - 1).max(1) as f32).collect()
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
        t.apply(h, w, &distances(h), &x, &mut out, &mut rng);
        assert_eq!(out, x, "bit for bit");
        // Without haze the distances are not read.
        t.apply(h, w, &[], &x, &mut out, &mut rng);
        assert_eq!(out, x);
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
            t.apply(h, w, &distances(h), &x, &mut out, &mut rng);
            (t, out)
        };
        let (t, a) = run(3);
        assert_eq!(a.len(), h * w);
        assert!(a.iter().all(|v| (0.0..=1.0).contains(v)), "{a:?}");
        assert!(t.dy <= 4 && t.dx <= 4 && t.brightness.abs() <= 0.2 && (0.7..=1.3).contains(&t.contrast), "{t:?}");
        assert!((-0.4f32.exp()..=0.4f32.exp()).contains(&t.gamma), "{t:?}");
        assert!((20.0..=200.0).contains(&t.haze_distance_m) && (HAZE_GREY.0..=HAZE_GREY.1).contains(&t.haze_grey), "{t:?}");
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
        t(|t| t.brightness = 0.25).apply(h, w, &[], &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.35, 0.55, 0.75, 0.95]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        // Mean 0.4; distances -0.3, -0.1, 0.1, 0.3 doubled.
        t(|t| t.contrast = 2.0).apply(h, w, &[], &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.0, 0.2, 0.6, 1.0]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        t(|t| t.gamma = 2.0).apply(h, w, &[], &x, &mut out, &mut rng);
        for (o, want) in out.iter().zip([0.01, 0.09, 0.25, 0.49]) {
            assert!((o - want).abs() < 1e-6, "{out:?}");
        }
        // Noise: zero mean, the stated spread, over many values.
        let n = 20_000;
        let grey = vec![0.5; n];
        let mut noisy = vec![0.0; n];
        t(|t| t.noise_std = 0.05).apply(1, n, &[], &grey, &mut noisy, &mut rng);
        let mean = noisy.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let sd = (noisy.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        // Standard error of the mean 0.05 / sqrt(20000) = 0.00035: 0.002 is over five of them.
        assert!((mean - 0.5).abs() < 0.002 && (sd - 0.05).abs() < 0.002, "mean {mean}, sd {sd}");
    }

    #[test]
    fn haze_blends_each_row_by_its_distance_by_hand() {
        // Two rows 20 m and 40 m away, haze of 20 m toward grey 0.8: the near row keeps
        // e^-1 = 0.3679 of its light, the far one e^-2 = 0.1353.
        let (h, w) = (2, 2);
        let x = [0.2, 0.4, 0.2, 0.4];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut out = [0.0; 4];
        let haze = Transform { haze_distance_m: 20.0, haze_grey: 0.8, ..Transform::IDENTITY };
        haze.apply(h, w, &[20.0, 40.0], &x, &mut out, &mut rng);
        let (k1, k2) = (0.367_879_4, 0.135_335_3);
        let want = [0.2 * k1 + 0.8 * (1.0 - k1), 0.4 * k1 + 0.8 * (1.0 - k1), 0.2 * k2 + 0.8 * (1.0 - k2), 0.4 * k2 + 0.8 * (1.0 - k2)];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-6, "{out:?} against {want:?}");
        }
        // Shifted one row down (crop at dy = 0 of a view padded by 1), the top row is the first
        // row repeated and both rows are hazed as the first row was: by the rows they came from.
        let shifted = Transform { pad: 1, dy: 0, dx: 1, ..haze };
        shifted.apply(h, w, &[20.0, 40.0], &x, &mut out, &mut rng);
        for (o, w) in out.iter().zip([want[0], want[1], want[0], want[1]]) {
            assert!((o - w).abs() < 1e-6, "{out:?}");
        }
    }

    #[test]
    fn the_rows_distances_follow_the_camera() {
        let render = RenderSettings::default();
        let d = row_distances(&render, InputShape::new(256, 691, 4));
        assert_eq!(d.len(), 64);
        // Above and at the horizon (row 120.3 of 256: pooled row 30) the far distance; below it
        // the road comes nearer row by row, to 2.4 m at the bottom.
        assert!(d[..31].iter().all(|&v| v == HAZE_FAR_M), "{d:?}");
        assert!(d[31..].windows(2).all(|p| p[1] < p[0]), "{d:?}");
        let bottom = render.ground_distance_m(254.0).unwrap();
        assert_eq!(d[63], bottom);
        assert!((2.3..2.5).contains(&bottom), "{bottom}");
    }
}
