//! Plane geometry of a road map, in metres, as the renderer and the overview picture need it.
//!
//! Axes follow CARLA's top-down view: x grows to the east (right on the overview picture),
//! y grows to the south (down on the overview picture). Headings are `atan2(dy, dx)` in radians,
//! so with y pointing down a positive heading change is a turn to the right (clockwise).

use serde::{Deserialize, Serialize};

/// A point or direction in the map plane, metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f32,
    pub y: f32,
}

// Named methods rather than operator traits keep the renderer's hot loops explicit and readable.
#[allow(clippy::should_implement_trait)]
impl Vec2 {
    pub const fn new(x: f32, y: f32) -> Self {
        Self { x, y }
    }
    pub fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
    pub fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
    pub fn scale(self, s: f32) -> Vec2 {
        Vec2::new(self.x * s, self.y * s)
    }
    pub fn dot(self, o: Vec2) -> f32 {
        self.x * o.x + self.y * o.y
    }
    /// z component of the 3-D cross product; with y pointing down, positive means `o` is to the
    /// right of `self`.
    pub fn cross(self, o: Vec2) -> f32 {
        self.x * o.y - self.y * o.x
    }
    pub fn length(self) -> f32 {
        self.dot(self).sqrt()
    }
    pub fn normalized(self) -> Vec2 {
        let l = self.length();
        if l > 0.0 {
            self.scale(1.0 / l)
        } else {
            self
        }
    }
    /// The unit vector of a heading (radians, `atan2(dy, dx)`).
    pub fn from_heading(heading: f32) -> Vec2 {
        Vec2::new(heading.cos(), heading.sin())
    }
}

/// The centreline of a two-way road between two junctions (each road listed once).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoadSegment {
    pub a: Vec2,
    pub b: Vec2,
}

/// Everything the renderer knows about the roads of a map.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoadGeometry {
    /// Road centrelines; junctions are where segment ends meet.
    pub segments: Vec<RoadSegment>,
    /// Width of one lane in metres; every road has one lane in each direction.
    pub lane_width: f32,
    /// Width of the sidewalk on each side of a road, metres.
    pub sidewalk_width: f32,
}

/// Where a node's camera stands and looks: on the arriving lane, before the junction.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    pub position: Vec2,
    /// Viewing direction, radians, `atan2(dy, dx)`.
    pub heading: f32,
}
