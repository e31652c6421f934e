//! The camera's sensor, the last step from brightness to bytes: exposure (a gain before the
//! clipping at white) and per-pixel noise.
//!
//! The noise is a fixed function of the pixel and the condition's seed: the sum of the four
//! bytes of one hash is close to Gaussian (Irwin-Hall), for the cost of a single hash.

use super::condition::Condition;
use super::noise::hash_bits;

/// Mean and standard deviation of the sum of four independent uniform bytes.
pub(crate) const BYTE_SUM_MEAN: f32 = 4.0 * 127.5;
/// `sqrt(4 * (256^2 - 1) / 12)`.
pub(crate) const BYTE_SUM_STD: f32 = 147.801_57;
/// Salt that keeps the noise pattern apart from the other uses of the condition seed.
pub(crate) const NOISE_SALT: u32 = 0x5E25_0125;

/// Exposure and noise of one condition.
pub(crate) struct Sensor {
    /// Grey levels per unit of brightness.
    pub(crate) gain: f32,
    /// Standard deviation of the noise, grey levels.
    pub(crate) noise: f32,
    pub(crate) seed: u32,
}

impl Sensor {
    pub fn of(c: &Condition) -> Sensor {
        let exposure = if c.exposure.is_finite() { c.exposure.max(0.0) } else { 1.0 };
        let noise = if c.noise.is_finite() { c.noise.max(0.0) } else { 0.0 };
        Sensor { gain: 255.0 * exposure, noise, seed: (c.seed ^ (c.seed >> 32)) as u32 ^ NOISE_SALT }
    }

    /// Whether bytes are plain `brightness * 255`, rounded (the reference sensor).
    pub fn is_plain(&self) -> bool {
        self.gain == 255.0 && self.noise == 0.0
    }

    /// The byte of pixel `(x, y)` for brightness `v`.
    pub fn byte(&self, v: f32, x: u32, y: u32) -> u8 {
        let mut level = v * self.gain + 0.5;
        if self.noise > 0.0 {
            level += self.noise * gaussian(x, y, self.seed);
        }
        level.clamp(0.0, 255.0) as u8
    }
}

/// Roughly standard normal noise for pixel `(x, y)`.
fn gaussian(x: u32, y: u32, seed: u32) -> f32 {
    let h = hash_bits(x as i32, y as i32, seed);
    let sum = (h & 0xff) + (h >> 8 & 0xff) + (h >> 16 & 0xff) + (h >> 24);
    (sum as f32 - BYTE_SUM_MEAN) / BYTE_SUM_STD
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_unit_spread_and_exposure_scales() {
        let n = 200_000u32;
        let samples: Vec<f32> = (0..n).map(|i| gaussian(i % 691, i / 691, 17)).collect();
        let mean = samples.iter().sum::<f32>() / n as f32;
        let var = samples.iter().map(|s| (s - mean) * (s - mean)).sum::<f32>() / n as f32;
        assert!(mean.abs() < 0.01 && (var.sqrt() - 1.0).abs() < 0.01, "mean {mean}, std {}", var.sqrt());
        let bright = Sensor::of(&Condition { exposure: 1.2, ..Condition::reference() });
        assert_eq!(bright.byte(0.5, 0, 0), 153);
        assert_eq!(bright.byte(0.9, 0, 0), 255, "clipped at white");
        assert!(Sensor::of(&Condition::reference()).is_plain());
    }
}
