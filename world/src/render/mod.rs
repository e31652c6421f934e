//! A small software renderer for the topological road map.
//!
//! [`render_views`] gives every node a grayscale front-view camera image of a procedural town
//! built around the road geometry (asphalt with markings, sidewalks, seeded buildings and street
//! trees), standing in for the CARLA camera. A [`Renderer`] shows any pose under any
//! [`Condition`] (sun, cloud, fog, a wet road, exposure and sensor noise, parked cars); the
//! reference condition gives exactly the `render_views` images. [`render_overview`] draws the
//! map graph top-down with labelled nodes and action-coloured edges, and [`font::draw_text`]
//! labels pictures with a built-in 5x7 bitmap font. Everything is deterministic: equal inputs
//! give equal bytes.
//!
//! [`Renderer`] is the reference implementation, the definition of the pictures; the world
//! renders with [`FastRenderer`] (`fast/`), which draws the same bytes several times faster.
//! [`bench`] times the two side by side.

pub mod bench;
mod cars;
pub mod condition;
pub mod fast;
pub mod font;
mod ground;
mod light;
mod noise;
pub mod overview;
pub mod raster;
mod roads;
mod scene;
mod sensor;
mod shading;
mod shadow;
pub mod view;

pub use overview::{edge_curve, node_pixels, render_overview, OverviewEdge, OverviewNode};
pub use condition::{Condition, Family};
pub use fast::{FastRenderer, GroundShading, Resolution};
pub use view::{render_views, Renderer};

/// Settings of the procedural camera renderer.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Horizontal field of view, degrees (clamped to 1..179).
    pub fov_deg: f32,
    /// Height of the camera above the road, metres.
    pub camera_height_m: f32,
    /// Seeds building placement, heights, facades (and the sky and ground texture).
    pub seed: u64,
}

impl RenderSettings {
    /// Forward distance in metres of the flat road seen at image row centre `row_centre` (a
    /// pixel row's centre is its index + 0.5), or `None` at and above the horizon: the depth a
    /// ground pixel of that row is drawn at, and so how much fog it is drawn through.
    pub fn ground_distance_m(&self, row_centre: f32) -> Option<f32> {
        let lens = view::Lens::new(self);
        let below = row_centre - lens.horizon;
        (below > 0.0).then(|| lens.camera_height * lens.focal / below)
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self { width: 691, height: 256, fov_deg: 120.0, camera_height_m: 1.6, seed: 0 }
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod condition_tests;
