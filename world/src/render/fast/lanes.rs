//! Lane-wise building blocks: the scalar primitives of the reference renderer (floor, the hash,
//! value noise, box-filter coverage) written so that a `for i in 0..L` loop over fixed arrays of
//! [`L`] pixels compiles to straight-line SSE2 code.
//!
//! Every function here performs exactly the IEEE f32 operations, in the same order, as its
//! counterpart in `noise.rs` (no reassociation, no reciprocal in place of a division, no fused
//! multiply-add), which is what keeps the fast renderer's bytes equal to the reference's. They
//! are copies rather than calls so that each is `#[inline(always)]` and branch-free: a `max`
//! written as `if a > b { a } else { b }` becomes one compare and blend per lane.

use super::super::noise::{LATTICE, TABLE};

/// Pixels handled together: two SSE2 registers of f32.
pub(crate) const L: usize = 8;

/// A group of [`L`] lane values.
pub(crate) type F = [f32; L];

/// `x as i32` (truncation, saturating at the `i32` range, NaN to 0) in a form the compiler
/// turns into one packed conversion per register: Rust's saturating `as` is lowered lane by
/// lane otherwise, and its scalar conversions were the largest single cost of the lane-wise
/// code. Gives exactly what `as` gives, for every input.
#[inline(always)]
pub(crate) fn to_i32(x: f32) -> i32 {
    const LIMIT: f32 = 2_147_483_648.0;
    let inside = x.abs() < LIMIT;
    let y = if inside { x } else { 0.0 };
    // SAFETY: `y` is finite and its truncation lies in the `i32` range (`|y| < 2^31`).
    let t = unsafe { y.to_int_unchecked::<i32>() };
    if inside {
        t
    } else if x >= LIMIT {
        i32::MAX
    } else if x <= -LIMIT {
        i32::MIN
    } else {
        0
    }
}

/// `noise::floor`.
#[inline(always)]
pub(crate) fn floor(x: f32) -> f32 {
    let t = to_i32(x) as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// `e^x`, approximately (Cephes' `expf`: a degree-5 polynomial on `[-ln 2 / 2, ln 2 / 2]` and
/// an exponent built from bits, within about 2 ulp of libm's), branch-free so that a lane loop of
/// it vectorises; libm's `expf` is one scalar call per lane. Only for pixels whose bytes may
/// differ from the reference's (the interpolated ground's fog). Inputs are clamped to
/// `[-87, 88]`, where the result is a normal float.
#[inline(always)]
pub(crate) fn exp_approx(x: f32) -> f32 {
    let x = max(min(x, 88.0), -87.0);
    let n = floor(x * std::f32::consts::LOG2_E + 0.5);
    let r = x - n * 0.693_359_4 + n * 2.121_944_4e-4;
    let mut p = 1.987_569_1e-4;
    p = p * r + 1.398_2e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 0.166_666_65;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    y * f32::from_bits(((to_i32(n) + 127) as u32) << 23)
}

/// `noise::max` (plain comparison, NaN goes to `b`).
#[inline(always)]
pub(crate) fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// `noise::min`.
#[inline(always)]
pub(crate) fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// `noise::unit`.
#[inline(always)]
pub(crate) fn unit(x: f32) -> f32 {
    max(min(x, 1.0), 0.0)
}

#[inline(always)]
pub(crate) fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// `noise::smoothstep`.
#[inline(always)]
pub(crate) fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
    smooth(((x - lo) / (hi - lo)).clamp(0.0, 1.0))
}

#[inline(always)]
pub(crate) fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

/// `noise::detail`.
#[inline(always)]
pub(crate) fn detail(footprint: f32, feature: f32) -> f32 {
    unit(1.0 - footprint / feature)
}

/// `noise::hash_bits`'s finaliser.
#[inline(always)]
pub(crate) fn mix(mut h: u32) -> u32 {
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

/// The part of `noise::hash_bits` that depends only on the seed.
#[inline(always)]
pub(crate) fn seed_term(seed: u32) -> u32 {
    seed.wrapping_mul(0xcb1a_b31f).rotate_left(7)
}

/// `noise::hash_bits(x, y, seed)` with `seed_term(seed)` worked out once.
#[inline(always)]
pub(crate) fn hash_bits(x: i32, y: i32, seed_term: u32) -> u32 {
    mix((x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841) ^ seed_term)
}

/// `noise::hash`.
#[inline(always)]
pub(crate) fn hash(x: i32, y: i32, seed_term: u32) -> f32 {
    // Below 2^24, so the signed conversion (which vectorises) gives the unsigned one's value.
    ((hash_bits(x, y, seed_term) >> 8) as i32) as f32 / (1u32 << 24) as f32
}

/// A pixel footprint's box filter (`noise::BoxFilter`): its width and reciprocal.
#[derive(Clone, Copy)]
pub(crate) struct Filter {
    pub width: f32,
    pub inv: f32,
}

impl Filter {
    /// `BoxFilter::new`.
    #[inline(always)]
    pub fn new(width: f32) -> Filter {
        let width = max(width, 1e-4);
        Filter { width, inv: 1.0 / width }
    }

    /// `BoxFilter::cover`.
    #[inline(always)]
    pub fn cover(self, d: f32, hw: f32) -> f32 {
        let lo = max(d - 0.5 * self.width, -hw);
        let hi = min(d + 0.5 * self.width, hw);
        unit((hi - lo) * self.inv)
    }

    /// `BoxFilter::periodic`, with `1.0 / period` passed in (worked out once per caller; a
    /// division gives the same float wherever it is done).
    #[inline(always)]
    pub fn periodic(self, x: f32, period: f32, inv_period: f32, on: f32) -> f32 {
        let integral = |x: f32| {
            let k = floor(x * inv_period);
            k * on + min(x - k * period, on)
        };
        unit((integral(x + 0.5 * self.width) - integral(x - 0.5 * self.width)) * self.inv)
    }
}

/// `noise::value_noise` of [`L`] points at once. The lattice indices and weights are worked
/// out lane-wise, the four table reads per lane are scalar loads (SSE2 has no gather), and the
/// blend is lane-wise again.
#[inline(always)]
pub(crate) fn value_noise(x: &F, y: &F, seed: u32) -> F {
    let mut idx = [[0u32; L]; 4];
    let (mut tx, mut ty) = ([0.0f32; L], [0.0f32; L]);
    for i in 0..L {
        let (fx, fy) = (floor(x[i]), floor(y[i]));
        let ix = (to_i32(fx) as u32).wrapping_add(seed);
        let iy = (to_i32(fy) as u32).wrapping_add(seed >> 6);
        let row0 = (iy % LATTICE) * LATTICE;
        let row1 = (iy.wrapping_add(1) % LATTICE) * LATTICE;
        let (c0, c1) = (ix % LATTICE, ix.wrapping_add(1) % LATTICE);
        idx[0][i] = row0 + c0;
        idx[1][i] = row0 + c1;
        idx[2][i] = row1 + c0;
        idx[3][i] = row1 + c1;
        tx[i] = smooth(x[i] - fx);
        ty[i] = smooth(y[i] - fy);
    }
    let mut v = [[0.0f32; L]; 4];
    for c in 0..4 {
        for i in 0..L {
            // Always in range (`LATTICE * LATTICE` entries); the mask lets the compiler see it.
            v[c][i] = TABLE[(idx[c][i] & (LATTICE * LATTICE - 1)) as usize];
        }
    }
    let mut out = [0.0f32; L];
    for i in 0..L {
        out[i] = lerp(lerp(v[0][i], v[1][i], tx[i]), lerp(v[2][i], v[3][i], tx[i]), ty[i]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::super::noise;
    use super::*;

    #[test]
    fn conversions_saturate_like_as() {
        let special = [0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5e9, -2.5e9, 2_147_483_648.0, -2_147_483_648.0,
            2_147_483_520.0, -2_147_483_520.0, 8_388_607.5, -8_388_607.5, 1e30, -1e30, f32::INFINITY,
            f32::NEG_INFINITY, f32::NAN, f32::MIN_POSITIVE, -f32::MIN_POSITIVE, 1e-40, -1e-40];
        for x in special {
            assert_eq!(to_i32(x), x as i32, "{x}");
            assert_eq!(floor(x).to_bits(), noise::floor(x).to_bits(), "{x}");
        }
    }

    #[test]
    fn lane_primitives_match_the_reference_bit_for_bit() {
        let mut x = [0.0f32; L];
        let mut y = [0.0f32; L];
        for round in 0..2000 {
            for i in 0..L {
                let k = (round * L + i) as f32;
                x[i] = k * 0.37 - 1700.0 + (k * 0.013).sin() * 5.0;
                y[i] = k * -0.91 + 300.0;
            }
            let seed = round as u32 * 7919;
            let v = value_noise(&x, &y, seed);
            for i in 0..L {
                assert_eq!(v[i].to_bits(), noise::value_noise(x[i], y[i], seed).to_bits());
                assert_eq!(floor(x[i]).to_bits(), noise::floor(x[i]).to_bits());
                assert_eq!(to_i32(x[i] * 1e7), (x[i] * 1e7) as i32);
                let (a, b) = (x[i] as i32, y[i] as i32);
                assert_eq!(hash(a, b, seed_term(seed)).to_bits(), noise::hash(a, b, seed).to_bits());
                let (w, d) = ((x[i] * 0.01).abs(), y[i] * 0.001);
                let (f, r) = (Filter::new(w), noise::BoxFilter::new(w));
                assert_eq!(f.cover(d, 0.7).to_bits(), r.cover(d, 0.7).to_bits());
                assert_eq!(f.periodic(d, 3.3, 1.0 / 3.3, 1.1).to_bits(), r.periodic(d, 3.3, 1.1).to_bits());
            }
        }
    }
}
