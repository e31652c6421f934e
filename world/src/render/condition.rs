//! Rendering conditions: light, weather, exposure and the camera's exact pose, each drawn
//! deterministically from a condition seed, so that one place can be shown as many different
//! pictures (the world's `variants` and `per_visit` appearances).
//!
//! [`Condition::reference`] is the neutral condition: it renders exactly the images of the
//! `fixed` world. Every other condition belongs to one [`Family`] (clear, overcast, fog, rain,
//! dusk), so whole families can be held out of training and shown only in tests.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::map::geometry::{CameraPose, Vec2};

/// A kind of weather and light. Families can be held out of training as a whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// Sun at any height, few clouds.
    Clear,
    /// Grey sky, flat light, no shadows.
    Overcast,
    /// Contrast falls quickly with distance.
    Fog,
    /// Wet, darker and glossier asphalt under a dark sky.
    Rain,
    /// Low sun, dim light, long shadows.
    Dusk,
}

impl Family {
    pub const ALL: [Family; 5] = [Family::Clear, Family::Overcast, Family::Fog, Family::Rain, Family::Dusk];

    /// The name configs and reports use.
    pub fn name(self) -> &'static str {
        match self {
            Family::Clear => "clear",
            Family::Overcast => "overcast",
            Family::Fog => "fog",
            Family::Rain => "rain",
            Family::Dusk => "dusk",
        }
    }

    pub fn from_name(s: &str) -> Option<Family> {
        Family::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// Everything about one picture of a place besides the place itself.
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    /// `None` for the reference condition.
    pub family: Option<Family>,
    /// The seed this condition was drawn from (also seeds its sensor noise and clutter).
    pub seed: u64,
    /// Compass direction the sunlight comes from, degrees (0 = +x, 90 = +y).
    pub sun_azimuth_deg: f32,
    /// Height of the sun above the horizon, degrees.
    pub sun_elevation_deg: f32,
    /// Cloud cover, 0 (clear) to 1 (flat grey sky, no direct light).
    pub overcast: f32,
    /// Distance at which fog has taken 63 % of a colour, metres.
    pub fog_distance_m: f32,
    /// Wetness of the road, 0 (dry) to 1 (after heavy rain).
    pub wetness: f32,
    /// Multiplier on brightness before the sensor's clipping.
    pub exposure: f32,
    /// Standard deviation of the sensor's per-pixel noise, in grey levels of 255.
    pub noise: f32,
    /// Camera moved along the lane (positive: towards the junction), metres.
    pub along_m: f32,
    /// Camera moved across the lane (positive: to the right), metres.
    pub across_m: f32,
    /// Camera turned (positive: to the right), degrees.
    pub yaw_deg: f32,
    /// Fraction of curb places with a parked car, 0 to 1.
    pub parked_cars: f32,
}

/// Most the camera moves along the lane either way, metres.
pub const MAX_ALONG_M: f32 = 3.0;
/// Most the camera moves across the lane either way, metres.
pub const MAX_ACROSS_M: f32 = 0.6;
/// Most the camera turns either way, degrees.
pub const MAX_YAW_DEG: f32 = 5.0;

impl Condition {
    /// The `fixed` world's condition: today's light, no fog beyond the usual haze, a dry road,
    /// no noise, the camera exactly at the node's pose, no parked cars.
    pub fn reference() -> Condition {
        Condition {
            family: None,
            seed: 0,
            sun_azimuth_deg: REFERENCE_SUN_AZIMUTH_DEG,
            sun_elevation_deg: REFERENCE_SUN_ELEVATION_DEG,
            overcast: 0.0,
            fog_distance_m: REFERENCE_FOG_DISTANCE_M,
            wetness: 0.0,
            exposure: 1.0,
            noise: 0.0,
            along_m: 0.0,
            across_m: 0.0,
            yaw_deg: 0.0,
            parked_cars: 0.0,
        }
    }

    /// A condition drawn from `seed`, of one of `families` (all of them when empty). The same
    /// arguments always give the same condition.
    pub fn draw(seed: u64, families: &[Family]) -> Condition {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_C0DE_u64.rotate_left(17));
        let families = if families.is_empty() { &Family::ALL[..] } else { families };
        let family = families[rng.random_range(0..families.len())];
        let mut c = Condition { family: Some(family), seed, ..Condition::reference() };
        c.sun_azimuth_deg = rng.random_range(0.0..360.0);
        c.along_m = rng.random_range(-MAX_ALONG_M..=MAX_ALONG_M);
        c.across_m = rng.random_range(-MAX_ACROSS_M..=MAX_ACROSS_M);
        c.yaw_deg = rng.random_range(-MAX_YAW_DEG..=MAX_YAW_DEG);
        c.parked_cars = rng.random_range(0.0..0.6);
        c.exposure = rng.random_range(0.8..1.2);
        c.noise = rng.random_range(1.0..5.0);
        match family {
            Family::Clear => {
                c.sun_elevation_deg = rng.random_range(20.0..70.0);
                c.overcast = rng.random_range(0.0..0.3);
                c.fog_distance_m = rng.random_range(150.0..400.0);
            }
            Family::Overcast => {
                c.sun_elevation_deg = rng.random_range(20.0..70.0);
                c.overcast = rng.random_range(0.7..1.0);
                c.fog_distance_m = rng.random_range(120.0..300.0);
            }
            Family::Fog => {
                c.sun_elevation_deg = rng.random_range(15.0..60.0);
                c.overcast = rng.random_range(0.5..1.0);
                c.fog_distance_m = rng.random_range(15.0..45.0);
            }
            Family::Rain => {
                c.sun_elevation_deg = rng.random_range(15.0..60.0);
                c.overcast = rng.random_range(0.8..1.0);
                c.fog_distance_m = rng.random_range(70.0..150.0);
                c.wetness = rng.random_range(0.6..1.0);
                c.exposure *= 0.92;
            }
            Family::Dusk => {
                c.sun_elevation_deg = rng.random_range(2.0..12.0);
                c.overcast = rng.random_range(0.0..0.5);
                c.fog_distance_m = rng.random_range(120.0..300.0);
                c.exposure *= 0.85;
                c.noise += 2.0;
            }
        }
        c
    }

    /// The pose the camera takes for a node's `pose` under this condition.
    pub fn camera(&self, pose: &CameraPose) -> CameraPose {
        let fwd = Vec2::from_heading(pose.heading);
        let right = Vec2::new(-fwd.y, fwd.x);
        CameraPose {
            position: pose.position.add(fwd.scale(self.along_m)).add(right.scale(self.across_m)),
            heading: pose.heading + self.yaw_deg.to_radians(),
        }
    }
}

/// The reference light, which the `fixed` world has always had: sunlight from north-north-east.
pub(crate) const REFERENCE_SUN_AZIMUTH_DEG: f32 = -63.18;
pub(crate) const REFERENCE_SUN_ELEVATION_DEG: f32 = 45.0;
pub(crate) const REFERENCE_FOG_DISTANCE_M: f32 = 170.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_and_cover_the_requested_families() {
        assert_eq!(Condition::draw(42, &[]), Condition::draw(42, &[]));
        assert_ne!(Condition::draw(42, &[]), Condition::draw(43, &[]));
        let only = [Family::Fog, Family::Rain];
        let seen: std::collections::BTreeSet<Family> = (0..200).map(|s| Condition::draw(s, &only).family.unwrap()).collect();
        assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![Family::Fog, Family::Rain]);
        let all: std::collections::BTreeSet<Family> = (0..200).map(|s| Condition::draw(s, &[]).family.unwrap()).collect();
        assert_eq!(all.len(), 5);
    }

    #[test]
    fn the_camera_moves_along_across_and_turns() {
        let c = Condition { along_m: 2.0, across_m: 0.5, yaw_deg: 90.0, ..Condition::reference() };
        let p = c.camera(&CameraPose { position: Vec2::new(10.0, 0.0), heading: 0.0 });
        assert!((p.position.x - 12.0).abs() < 1e-5 && (p.position.y - 0.5).abs() < 1e-5, "{p:?}");
        assert!((p.heading - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(Condition::reference().camera(&CameraPose { position: Vec2::new(1.0, 2.0), heading: 0.3 }).heading, 0.3);
    }
}
