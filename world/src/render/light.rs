//! The light of one [`Condition`]: where the sun is and how strong, how bright the scene, the
//! sky and the fog are, how wet the road is. Worked out once per render and read by every
//! shading function.
//!
//! Every quantity is written so that the reference condition gives back exactly the numbers the
//! `fixed` world has always been shaded with: factors that are 1 there are ratios of equal
//! values, terms that are 0 there are products with a zero, and effects the reference never had
//! (cast shadows, the glow and glare of a low sun, lit windows, the sunny side of tree crowns)
//! come only with a drawn condition, one that has a [`Family`](super::Family), rather than being
//! set to a tiny value. That is what keeps the reference images byte-identical.

use super::condition::{Condition, REFERENCE_FOG_DISTANCE_M, REFERENCE_SUN_AZIMUTH_DEG, REFERENCE_SUN_ELEVATION_DEG};
use super::noise::smoothstep;
use crate::map::geometry::Vec2;

/// Horizontal direction the reference sunlight comes from (north-north-east); lit walls face
/// it. Other azimuths rotate this vector, so its length (slightly under 1) is kept everywhere.
const REFERENCE_SUN: Vec2 = Vec2::new(0.45, -0.89);
/// Part of a wall's light that does not depend on which way the wall faces.
const WALL_AMBIENT: f32 = 0.78;
/// Under the reference sun, a wall facing it gains this much and one facing away loses it.
const WALL_SUN: f32 = 0.22;
/// Share of the direct sunlight that a fully overcast sky still lets through.
const OVERCAST_DIRECT: f32 = 0.1;
/// Light from the sky alone on the ground, in units of the direct sunlight at the zenith.
const SKY_AMBIENT: f32 = 0.55;
/// The camera's automatic exposure makes up for part of a loss of light: picture brightness
/// follows the scene's illumination to this power.
const AUTO_EXPOSURE: f32 = 0.4;
/// The sky itself, being the light source, dims less than the scene: to this power of it.
const SKY_DIMMING: f32 = 0.5;
/// Darkening of the ground in the shadow of a building under a clear sun well above the horizon.
const SHADOW_DEPTH: f32 = 0.55;
/// Cast shadows fade out as the sun sinks through this band of elevations, degrees, and as the
/// cloud cover thickens through this band.
const SHADOW_FADE_DEG: (f32, f32) = (-1.0, 6.0);
const SHADOW_CLOUD_FADE: (f32, f32) = (0.3, 0.85);
/// A low sun lights the walls that face it this much more (at full direct light), on top of
/// the usual sun side; it fades in below the glow band's upper elevation.
const LOW_SUN_WALL: f32 = 0.3;
/// A shadow reaches at most this far from the thing that casts it, metres (a sun on the
/// horizon would throw it to infinity; past this the fog has taken it anyway).
pub(crate) const MAX_SHADOW_M: f32 = 120.0;
/// Grey a dense overcast sky tends to, and the grey of its cloud base.
const OVERCAST_SKY: f32 = 0.80;
const OVERCAST_CLOUD: f32 = 0.70;
/// How much thicker clouds darken an overcast sky (per unit of cloud noise).
const CLOUD_LUMPS: f32 = 0.28;
/// The reference clouds: white, covering 85 % where they are thick, between these noise levels.
const CLOUD_WHITE: f32 = 0.98;
const CLOUD_COVER: f32 = 0.85;
const CLOUD_LEVELS: (f32, f32) = (0.5, 0.78);
/// Noise levels a full overcast starts and saturates its cloud deck at.
const OVERCAST_CLOUD_LEVELS: (f32, f32) = (0.12, 0.55);
/// The reference fog's grey, and the grey an overcast fog tends to.
const FOG: f32 = 0.80;
const OVERCAST_FOG: f32 = 0.78;
/// The sky reads as this deep a layer of air: thick fog greys it over completely, metres.
const SKY_FOG_DEPTH: f32 = 400.0;
/// Brightening of the horizon sky toward a low sun, and the band of elevations it fades over.
const SUN_GLOW: f32 = 0.22;
const GLOW_FADE_DEG: (f32, f32) = (6.0, 25.0);
/// Windows lit from inside once the sun is this low (fraction of all windows, and the band of
/// elevations over which they come on, degrees).
const LIT_WINDOWS: f32 = 0.28;
const LIT_WINDOWS_DEG: (f32, f32) = (3.0, 12.0);
/// How much a tree crown's sunny side brightens, at full direct light.
const TREE_SUN_SIDE: f32 = 0.12;

/// Everything the shading functions need to know about one condition's light.
pub(crate) struct Light {
    /// Horizontal direction the sunlight comes from (length as [`REFERENCE_SUN`]).
    pub sun: Vec2,
    /// A wall with outward normal `n` gets `wall_base + wall_gain * n.dot(sun)`, plus
    /// `wall_glare * max(0, n.dot(sun))` (see [`Light::wall`]).
    pub wall_base: f32,
    pub wall_gain: f32,
    pub wall_glare: f32,
    /// Brightness factor of everything lit (ground, trees, cars), 1 for the reference.
    pub level: f32,
    pub sky: SkyLook,
    pub fog_colour: f32,
    pub fog_distance: f32,
    /// Cast shadows, when the condition has them.
    pub shadow: Option<SunShadow>,
    /// Wetness of the road, 0 to 1.
    pub wetness: f32,
    /// Fraction of windows lit from inside.
    pub lit_windows: f32,
    /// Brightening of the sunny side of tree crowns (0 without cast shadows).
    pub tree_sun_side: f32,
}

/// The sky of one condition (see [`super::shading::sky`]).
pub(crate) struct SkyLook {
    pub overcast: f32,
    /// Grey the clear gradient is pulled to by the overcast.
    pub grey: f32,
    pub cloud_levels: (f32, f32),
    pub cloud_white: f32,
    pub cloud_lumps: f32,
    pub cover: f32,
    /// Brightening toward the sun near the horizon (0: none).
    pub glow: f32,
    /// Brightness factor of the whole sky.
    pub level: f32,
    /// Share of the sky's own brightness left through the fog (1: the sky is not fogged).
    pub fog_keep: f32,
    pub fog_colour: f32,
}

/// The shadows of one condition's sun.
pub(crate) struct SunShadow {
    /// Where the shadow of a point one metre up falls, relative to its foot.
    pub per_metre: Vec2,
    /// Unit horizontal vector toward the sun.
    pub toward_sun: Vec2,
    /// Factor the sun's elevation stretches a round shadow by along [`SunShadow::toward_sun`].
    pub stretch: f32,
    /// Share of the ground's light a full shadow takes away.
    pub depth: f32,
}

impl Light {
    pub fn of(c: &Condition) -> Light {
        let overcast = finite_or(c.overcast, 0.0).clamp(0.0, 1.0);
        let elevation = finite_or(c.sun_elevation_deg, REFERENCE_SUN_ELEVATION_DEG).clamp(0.0, 90.0);
        let azimuth = finite_or(c.sun_azimuth_deg, REFERENCE_SUN_AZIMUTH_DEG);
        let direct = 1.0 - (1.0 - OVERCAST_DIRECT) * overcast;
        // Ratios to the reference: exactly 1 there (a value divided by itself).
        let illumination = |elev_deg: f32, direct: f32| SKY_AMBIENT + direct * elev_deg.to_radians().sin();
        let scene = illumination(elevation, direct) / illumination(REFERENCE_SUN_ELEVATION_DEG, 1.0);
        let level = scene.powf(AUTO_EXPOSURE);
        let wall_slant = elevation.to_radians().cos() / REFERENCE_SUN_ELEVATION_DEG.to_radians().cos();
        let sun = rotate(REFERENCE_SUN, (azimuth - REFERENCE_SUN_AZIMUTH_DEG).to_radians());
        let fog_distance = finite_or(c.fog_distance_m, REFERENCE_FOG_DISTANCE_M).max(1.0);
        let fog_colour = (FOG + (OVERCAST_FOG - FOG) * overcast) * level.powf(SKY_DIMMING);
        let low_sun = |band: (f32, f32)| 1.0 - smoothstep(band.0, band.1, elevation);
        // The reference condition has no family and the fixed world has never had these.
        let shadows = c.family.is_some();
        Light {
            sun,
            wall_base: WALL_AMBIENT * level,
            wall_gain: WALL_SUN * level * direct * wall_slant,
            wall_glare: if shadows { LOW_SUN_WALL * direct * low_sun(GLOW_FADE_DEG) } else { 0.0 },
            level,
            sky: SkyLook {
                overcast,
                grey: OVERCAST_SKY,
                cloud_levels: (
                    CLOUD_LEVELS.0 + (OVERCAST_CLOUD_LEVELS.0 - CLOUD_LEVELS.0) * overcast,
                    CLOUD_LEVELS.1 + (OVERCAST_CLOUD_LEVELS.1 - CLOUD_LEVELS.1) * overcast,
                ),
                cloud_white: CLOUD_WHITE - (CLOUD_WHITE - OVERCAST_CLOUD) * overcast,
                cloud_lumps: CLOUD_LUMPS * overcast,
                cover: CLOUD_COVER + (1.0 - CLOUD_COVER) * overcast,
                glow: if shadows { SUN_GLOW * (1.0 - overcast) * low_sun(GLOW_FADE_DEG) } else { 0.0 },
                level: level.powf(SKY_DIMMING),
                fog_keep: (-(SKY_FOG_DEPTH / fog_distance - SKY_FOG_DEPTH / REFERENCE_FOG_DISTANCE_M).max(0.0)).exp(),
                fog_colour,
            },
            fog_colour,
            fog_distance,
            shadow: shadows.then(|| SunShadow::new(sun, elevation, overcast)),
            wetness: finite_or(c.wetness, 0.0).clamp(0.0, 1.0),
            lit_windows: if shadows { LIT_WINDOWS * low_sun(LIT_WINDOWS_DEG) } else { 0.0 },
            tree_sun_side: if shadows { TREE_SUN_SIDE * direct } else { 0.0 },
        }
    }

    /// The light on a wall (or a car's side) whose outward unit normal is `n`.
    pub fn wall(&self, n: Vec2) -> f32 {
        let facing = n.dot(self.sun);
        self.wall_base + self.wall_gain * facing + self.wall_glare * facing.max(0.0)
    }

    /// The fog of one distance, for applying it to many pixels.
    pub fn fog(&self, distance: f32) -> Fog {
        Fog { keep: (-distance / self.fog_distance).exp(), colour: self.fog_colour }
    }
}

impl SunShadow {
    /// Where the shadow of a point `height` metres up falls, relative to its foot (at most
    /// [`MAX_SHADOW_M`] away).
    pub fn offset(&self, height: f32) -> Vec2 {
        let offset = self.per_metre.scale(height);
        let len = offset.length();
        if len > MAX_SHADOW_M {
            offset.scale(MAX_SHADOW_M / len)
        } else {
            offset
        }
    }

    fn new(sun: Vec2, elevation_deg: f32, overcast: f32) -> SunShadow {
        let toward_sun = sun.normalized();
        let (sin, cos) = elevation_deg.to_radians().sin_cos();
        let per_metre = (cos / sin.max(1e-6)).min(MAX_SHADOW_M);
        SunShadow {
            per_metre: toward_sun.scale(-per_metre),
            toward_sun,
            stretch: (1.0 / sin.max(1e-6)).min(MAX_SHADOW_M),
            depth: SHADOW_DEPTH
                * smoothstep(SHADOW_FADE_DEG.0, SHADOW_FADE_DEG.1, elevation_deg)
                * (1.0 - smoothstep(SHADOW_CLOUD_FADE.0, SHADOW_CLOUD_FADE.1, overcast)),
        }
    }
}

/// The fog of one distance.
pub(crate) struct Fog {
    pub(crate) keep: f32,
    pub(crate) colour: f32,
}

impl Fog {
    pub fn apply(&self, c: f32) -> f32 {
        self.colour + (c - self.colour) * self.keep
    }
}

/// `v` turned by `angle` radians (exactly `v` for an angle of 0).
fn rotate(v: Vec2, angle: f32) -> Vec2 {
    let (sin, cos) = angle.sin_cos();
    Vec2::new(v.x * cos - v.y * sin, v.x * sin + v.y * cos)
}

fn finite_or(v: f32, fallback: f32) -> f32 {
    if v.is_finite() {
        v
    } else {
        fallback
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_light_is_the_old_constant_light() {
        let l = Light::of(&Condition::reference());
        assert_eq!((l.sun.x, l.sun.y), (REFERENCE_SUN.x, REFERENCE_SUN.y));
        assert_eq!((l.wall_base, l.wall_gain, l.wall_glare, l.level), (WALL_AMBIENT, WALL_SUN, 0.0, 1.0));
        assert_eq!((l.fog_colour, l.fog_distance, l.sky.fog_keep, l.sky.level), (FOG, 170.0, 1.0, 1.0));
        assert_eq!((l.sky.cloud_levels, l.sky.cloud_white, l.sky.cover), (CLOUD_LEVELS, CLOUD_WHITE, CLOUD_COVER));
        assert!(l.shadow.is_none() && l.sky.glow == 0.0 && l.lit_windows == 0.0 && l.tree_sun_side == 0.0);
    }

    #[test]
    fn overcast_flattens_and_dims_and_a_low_sun_lengthens_shadows() {
        let overcast = Light::of(&Condition { overcast: 1.0, ..Condition::reference() });
        assert!(overcast.wall_gain < 0.1 * WALL_SUN && overcast.level < 1.0);
        let drawn = |elev: f32| {
            Light::of(&Condition {
                family: Some(crate::render::Family::Clear),
                sun_elevation_deg: elev,
                ..Condition::reference()
            })
        };
        let (high, low) = (drawn(60.0), drawn(8.0));
        let len = |l: &Light| l.shadow.as_ref().unwrap().per_metre.length();
        assert!(len(&low) > 5.0 * len(&high), "{} {}", len(&low), len(&high));
        assert!(low.sky.glow > 0.0 && high.sky.glow == 0.0 && low.lit_windows > 0.0);
        let foggy = Light::of(&Condition { fog_distance_m: 30.0, ..Condition::reference() });
        assert!(foggy.sky.fog_keep < 0.01);
    }
}
