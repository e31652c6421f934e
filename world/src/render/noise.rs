//! Deterministic hash noise and box-filtered coverage helpers.
//!
//! Everything here is a pure function of its arguments, so renders are reproducible bit for bit.
//! The coverage helpers integrate a pattern over a pixel's footprint instead of point-sampling
//! it, which is what keeps far-away lane dashes and window grids from turning into moiré.

/// `x.floor()` without a libm call (the baseline x86-64 target has no rounding instruction);
/// exact for `|x| < 2^31`, which covers every coordinate the renderer meets.
pub(crate) fn floor(x: f32) -> f32 {
    let t = x as i32 as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// A well-mixed hash of a lattice point, in `[0, 1)`.
pub(crate) fn hash(x: i32, y: i32, seed: u32) -> f32 {
    (hash_bits(x, y, seed) >> 8) as f32 / (1u32 << 24) as f32
}

/// All 32 bits of the hash behind [`hash`].
pub(crate) fn hash_bits(x: i32, y: i32, seed: u32) -> u32 {
    mix((x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f).rotate_left(7))
}

const fn mix(mut h: u32) -> u32 {
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

/// Value noise reads its lattice from this table, which tiles every `LATTICE` units: hashing four
/// corners per sample was the renderer's single largest cost.
pub(crate) const LATTICE: u32 = 64;
pub(crate) static TABLE: [f32; (LATTICE * LATTICE) as usize] = lattice_table();

const fn lattice_table() -> [f32; (LATTICE * LATTICE) as usize] {
    let mut t = [0.0; (LATTICE * LATTICE) as usize];
    let mut i = 0;
    while i < t.len() {
        t[i] = (mix(i as u32 ^ 0x5bd1_e995) >> 8) as f32 / (1u32 << 24) as f32;
        i += 1;
    }
    t
}

/// Smooth value noise in `[0, 1)` with features about one unit across; `seed` shifts the pattern.
pub(crate) fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (fx, fy) = (floor(x), floor(y));
    let ix = (fx as i32 as u32).wrapping_add(seed);
    let iy = (fy as i32 as u32).wrapping_add(seed >> 6);
    let at =
        |dx: u32, dy: u32| TABLE[((iy.wrapping_add(dy) % LATTICE) * LATTICE + ix.wrapping_add(dx) % LATTICE) as usize];
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    lerp(lerp(at(0, 0), at(1, 0), tx), lerp(at(0, 1), at(1, 1), tx), ty)
}

pub(crate) fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

pub(crate) fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

pub(crate) fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
    smooth(((x - lo) / (hi - lo)).clamp(0.0, 1.0))
}

/// How much detail of size `feature` survives a footprint of `footprint`: 1 when the
/// footprint is small, fading to 0 once it is as large as the feature.
pub(crate) fn detail(footprint: f32, feature: f32) -> f32 {
    unit(1.0 - footprint / feature)
}

// Plain comparisons: `f32::max` and friends also order NaNs, which costs instructions in the
// innermost loops, and NaN cannot reach them in a way that matters for a pixel.
pub(crate) fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

pub(crate) fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

pub(crate) fn unit(x: f32) -> f32 {
    max(min(x, 1.0), 0.0)
}

/// A box filter `width` wide (a pixel's footprint along one axis), with its reciprocal kept so
/// the many coverage tests of one pixel cost no divisions.
#[derive(Clone, Copy)]
pub(crate) struct BoxFilter {
    pub(crate) width: f32,
    pub(crate) inv: f32,
}

impl BoxFilter {
    pub fn new(width: f32) -> BoxFilter {
        let width = max(width, 1e-4);
        BoxFilter { width, inv: 1.0 / width }
    }

    /// Fraction of the filter, centred at `d`, that lies inside `|x| <= hw`.
    pub fn cover(self, d: f32, hw: f32) -> f32 {
        let lo = max(d - 0.5 * self.width, -hw);
        let hi = min(d + 0.5 * self.width, hw);
        unit((hi - lo) * self.inv)
    }

    /// Like [`BoxFilter::cover`] for a pattern that is on over `[0, on)` of every `period`.
    pub fn periodic(self, x: f32, period: f32, on: f32) -> f32 {
        let inv_period = 1.0 / period;
        let integral = |x: f32| {
            let k = floor(x * inv_period);
            k * on + min(x - k * period, on)
        };
        unit((integral(x + 0.5 * self.width) - integral(x - 0.5 * self.width)) * self.inv)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_is_exact_for_box_filters() {
        let (narrow, unit) = (BoxFilter::new(0.5), BoxFilter::new(1.0));
        assert_eq!(narrow.cover(0.0, 1.0), 1.0);
        assert_eq!(narrow.cover(5.0, 1.0), 0.0);
        assert!((unit.cover(1.0, 1.0) - 0.5).abs() < 1e-6);
        // A footprint much wider than the pattern sees its duty cycle.
        assert!((BoxFilter::new(600.0).periodic(3.7, 6.0, 3.0) - 0.5).abs() < 0.01);
        let thin = BoxFilter::new(0.1);
        assert!(thin.periodic(1.0, 6.0, 3.0) > 0.9999);
        assert!(thin.periodic(4.0, 6.0, 3.0) < 1e-4);
        for x in [-3.5f32, -0.2, 0.0, 0.7, 1e6] {
            assert_eq!(floor(x), x.floor());
        }
    }

    #[test]
    fn noise_is_bounded_and_deterministic() {
        for i in 0..1000 {
            let (x, y) = (i as f32 * 0.37 - 100.0, i as f32 * 0.91);
            let v = value_noise(x, y, 7);
            assert!((0.0..1.0).contains(&v));
            assert_eq!(v, value_noise(x, y, 7));
        }
        assert_ne!(hash(1, 2, 3), hash(1, 2, 4));
    }
}
