//! Brightness of the sky, of building walls and of trees, all in `[0, 1]`, before fog, under
//! one condition's [`Light`].
//!
//! Textures are evaluated with box-filtered coverage over the pixel footprint (`du` along a wall,
//! `dv` up it) so window grids average out with distance instead of aliasing.

use super::light::{Light, SkyLook};
use super::noise::{detail, floor, hash, smoothstep, value_noise, BoxFilter};
use super::scene::{Building, Tree};
use crate::map::geometry::Vec2;

/// Altitude of the cloud layer, metres: sets how cloud size shrinks toward the horizon.
pub(crate) const CLOUD_ALTITUDE: f32 = 400.0;
/// Sharpness of the glow around a low sun (power of the cosine of the angle to it).
pub(crate) const GLOW_POWER: i32 = 8;
/// How quickly the glow fades with elevation above the horizon (per unit of its tangent).
pub(crate) const GLOW_FALLOFF: f32 = 5.0;
/// Brightness of a window lit from inside, whatever the daylight.
pub(crate) const LIT_PANE: f32 = 0.95;
/// Salt of the hash that picks which windows are lit (apart from the pane-variation hash).
pub(crate) const LIT_SALT: u32 = 0x0B5E_55ED;

/// Sky seen at elevation `tan_elev` (tangent of the angle above the horizon), whose ray meets
/// the cloud layer above `cloud_at(height)` on the ground plane; `toward_sun` is the cosine of
/// the horizontal angle between the ray and the sun.
pub(crate) fn sky(tan_elev: f32, cloud_at: impl Fn(f32) -> Vec2, seed: u32, look: &SkyLook, toward_sun: f32) -> f32 {
    let clear = 0.90 - 0.36 * (1.0 - (-2.5 * tan_elev).exp());
    let base = clear + (look.grey - clear) * look.overcast;
    let fade = smoothstep(0.01, 0.12, tan_elev);
    let mut v = if fade == 0.0 {
        base
    } else {
        let p = cloud_at(CLOUD_ALTITUDE / tan_elev);
        let n = 0.65 * value_noise(p.x / 260.0, p.y / 260.0, seed)
            + 0.35 * value_noise(p.x / 80.0, p.y / 80.0, seed ^ 0x9e37);
        let cloud = smoothstep(look.cloud_levels.0, look.cloud_levels.1, n) * fade;
        // Under an overcast the thicker parts of the deck are the darker ones.
        let white = look.cloud_white - look.cloud_lumps * (n - 0.5);
        base + (white - base) * look.cover * cloud
    };
    if look.glow > 0.0 && toward_sun > 0.0 {
        v += look.glow * toward_sun.powi(GLOW_POWER) * (-GLOW_FALLOFF * tan_elev).exp();
    }
    v *= look.level;
    if look.fog_keep < 1.0 {
        v = look.fog_colour + (v - look.fog_colour) * look.fog_keep;
    }
    v
}

/// One wall of a building as the ray meets it.
pub(crate) struct Wall<'a> {
    pub building: &'a Building,
    /// Outward unit normal.
    pub normal: Vec2,
    pub length: f32,
}

impl<'a> Wall<'a> {
    /// The vertical strip of this wall that one image column sees, `u` metres along the wall,
    /// for a pixel footprint of `du` along and `dv` up the wall. Everything that depends on `u`
    /// alone is worked out here, once per column.
    pub fn strip(&self, u: f32, du: f32, dv: f32, light: &Light) -> Strip<'a> {
        let b = self.building;
        let fu = BoxFilter::new(du);
        let bays = floor((self.length - 1.2) / b.bay).max(1.0);
        let margin = 0.5 * (self.length - bays * b.bay);
        let win_w = b.bay * b.window_u;
        let door_bay = (b.id % (bays as u32).max(1)) as f32;
        Strip {
            building: b,
            light: light.wall(self.normal),
            lit_windows: light.lit_windows,
            columns: fu.periodic(u - margin - 0.5 * (b.bay - win_w), b.bay, win_w)
                * fu.cover(u - 0.5 * self.length, 0.5 * self.length - margin),
            door: fu.cover(u - margin - (door_bay + 0.5) * b.bay, 0.6),
            bay: floor((u - margin) / b.bay) as i32,
            floors: floor((b.height - 0.8) / b.floor_height),
            variation: detail(du.max(dv), 1.0),
            fv: BoxFilter::new(dv),
        }
    }
}

/// One column's view of a wall, see [`Wall::strip`].
pub(crate) struct Strip<'a> {
    pub(crate) building: &'a Building,
    pub(crate) light: f32,
    /// Fraction of windows lit from inside.
    pub(crate) lit_windows: f32,
    /// Coverage of window columns and of the door across this strip.
    pub(crate) columns: f32,
    pub(crate) door: f32,
    pub(crate) bay: i32,
    pub(crate) floors: f32,
    /// How much per-window variation survives the footprint.
    pub(crate) variation: f32,
    pub(crate) fv: BoxFilter,
}

impl Strip<'_> {
    /// Brightness `z` metres up the wall.
    pub fn shade(&self, z: f32) -> f32 {
        let (b, fv) = (self.building, self.fv);
        let fh = b.floor_height;
        let win_h = fh * b.window_v;
        // Upper floors get a regular grid; the ground floor gets taller shop windows and a door.
        let upper = fv.periodic(z - 0.55 * (fh - win_h), fh, win_h)
            * fv.cover(z - 0.5 * (fh + self.floors * fh), 0.5 * (self.floors - 1.0) * fh);
        let window = self.columns * (upper + fv.cover(z - 1.7, 0.75));
        let storey = floor(z / fh) as i32;
        let mut pane = b.glass + 0.2 * (hash(self.bay, storey, b.id) - 0.5) * self.variation;
        if self.lit_windows > 0.0 {
            // Single lit windows where they can be told apart, their average share further off.
            let lit = if hash(self.bay, storey, b.id ^ LIT_SALT) < self.lit_windows { 1.0 } else { 0.0 };
            let share = lit * self.variation + self.lit_windows * (1.0 - self.variation);
            pane += (LIT_PANE / self.light - pane) * share;
        }
        let door = self.door * fv.cover(z - 1.1, 1.1);
        let mut c = b.facade + 0.12 * fv.cover(z - (b.height - 0.3), 0.3) - 0.1 * fv.cover(z - 0.25, 0.25);
        c += (pane - c) * window;
        c += (0.15 - c) * door;
        c * self.light
    }
}

/// Brightness of a tree's crown at signed lateral offset `e` from its axis and height `z`;
/// `sun_side` is how much brighter the crown's edge at `e = radius` is for the sun.
pub(crate) fn crown(t: &Tree, e: f32, z: f32, footprint: f32, sun_side: f32, level: f32) -> f32 {
    let (nx, nz) = (e / t.radius, (z - t.crown_z) / t.radius);
    let light = 0.85 + 0.35 * nz.clamp(-1.0, 1.0) - 0.15 * nx.abs() + sun_side * nx;
    let leaves = value_noise(e * 2.5 + t.id as f32 * 7.3, z * 2.5, t.id) - 0.5;
    (t.shade * light + 0.2 * leaves * detail(footprint, 0.4)).max(0.0) * level
}

/// Brightness of a trunk.
pub(crate) const TRUNK: f32 = 0.17;
