//! Brightness to bytes for one row (`Sensor::byte`), [`L`] pixels at a time: the gain, the
//! per-pixel noise hash and the clipping are all lane-wise integer and float operations.

use super::super::sensor::{Sensor, BYTE_SUM_MEAN, BYTE_SUM_STD};
use super::lanes::{hash_bits, seed_term, to_i32, L};

/// Writes the bytes of row `y` (`value` is that row's brightness) into `out`.
#[inline(always)]
pub(crate) fn row(sensor: &Sensor, y: u32, value: &[f32], out: &mut [u8]) {
    let plain = sensor.is_plain();
    let seed = seed_term(sensor.seed);
    let (gain, noise) = (sensor.gain, sensor.noise);
    let mut chunks = value.chunks_exact(L).zip(out.chunks_exact_mut(L));
    let mut x0 = 0u32;
    for (v, px) in &mut chunks {
        let mut level = [0.0f32; L];
        if plain {
            for i in 0..L {
                level[i] = v[i] * 255.0 + 0.5;
            }
        } else {
            for i in 0..L {
                level[i] = v[i] * gain + 0.5;
            }
            if noise > 0.0 {
                for i in 0..L {
                    level[i] += noise * gaussian(x0 + i as u32, y, seed);
                }
            }
        }
        for i in 0..L {
            // In [0, 255] after the clamp (NaN stays NaN and becomes 0 either way).
            px[i] = to_i32(level[i].clamp(0.0, 255.0)) as u8;
        }
        x0 += L as u32;
    }
    let n = value.len() - value.len() % L;
    for (i, (v, px)) in value[n..].iter().zip(&mut out[n..]).enumerate() {
        *px = if plain { (v * 255.0 + 0.5).clamp(0.0, 255.0) as u8 } else { sensor.byte(*v, (n + i) as u32, y) };
    }
}

/// `sensor::gaussian` with the seed's hash term worked out once.
#[inline(always)]
fn gaussian(x: u32, y: u32, seed_term: u32) -> f32 {
    let h = hash_bits(x as i32, y as i32, seed_term);
    let sum = (h & 0xff) + (h >> 8 & 0xff) + (h >> 16 & 0xff) + (h >> 24);
    // At most 1020, so the signed conversion (which vectorises) gives the same float.
    (sum as i32 as f32 - BYTE_SUM_MEAN) / BYTE_SUM_STD
}
