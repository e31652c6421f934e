//! Per-row quantities that depend only on the lens: for a flat ground plane under a level
//! pinhole camera, everything about a row (the forward depth of its ground, how far a pixel's
//! footprint reaches along the ray, the elevation of its sky, its mirror row and reflectance)
//! is the same in every column, so it is worked out once per renderer instead of per pixel.
//!
//! Each entry is computed with the very expression the reference uses per pixel, so reading it
//! from the table gives the same float.

use super::super::shading::{CLOUD_ALTITUDE, GLOW_FALLOFF};
use super::super::view::{Lens, FAR_GROUND_M, WATER_REFLECTANCE};
use super::lanes::smoothstep;

/// One row's lens quantities.
#[derive(Clone, Copy, Default)]
pub(crate) struct Row {
    /// Ground: whether the row sees ground nearer than the far limit, its forward depth `t`,
    /// `t / focal` (a column's ground step is `right * t / focal`) and `t^2 / (h * focal)` (a
    /// row's ground step is `d` times this).
    pub ground: bool,
    pub t: f32,
    pub t_focal: f32,
    pub t_row: f32,
    /// Sky: the clear sky's brightness, the cloud fade-in, the distance to the cloud layer
    /// along the ray's ground direction, and the glow's falloff.
    pub clear: f32,
    pub fade: f32,
    pub cloud_dist: f32,
    pub glow_falloff: f32,
    /// Wet-road mirror: the mirrored row and the Schlick reflectance.
    pub mirrored: f32,
    pub reflectance: f32,
}

pub(crate) fn rows(lens: &Lens) -> Vec<Row> {
    (0..lens.height)
        .map(|y| {
            let yc = y as f32 + 0.5;
            // view.rs `View::ground`.
            let below = yc - lens.horizon;
            let t = lens.camera_height * lens.focal / below;
            // view.rs `View::column`, sky rows, and shading.rs `sky`.
            let tan_elev = (lens.horizon - (y as f32 + 0.5)) / lens.focal;
            // view.rs `View::mirror`.
            let slope = (yc - lens.horizon) / lens.focal;
            let cos = slope / (1.0 + slope * slope).sqrt();
            Row {
                ground: below > 0.0 && t < FAR_GROUND_M,
                t,
                t_focal: t / lens.focal,
                t_row: t * t / (lens.camera_height * lens.focal),
                clear: 0.90 - 0.36 * (1.0 - (-2.5 * tan_elev).exp()),
                fade: smoothstep(0.01, 0.12, tan_elev),
                cloud_dist: CLOUD_ALTITUDE / tan_elev,
                glow_falloff: (-GLOW_FALLOFF * tan_elev).exp(),
                mirrored: 2.0 * lens.horizon - yc,
                reflectance: WATER_REFLECTANCE + (1.0 - WATER_REFLECTANCE) * (1.0 - cos).powi(5),
            }
        })
        .collect()
}
