//! Parked cars: a low body and a glazed cabin, parked half up on the curb of both sides of every
//! street, clear of the driving line.
//!
//! The parking slots are fixed per town (every [`SLOT_PITCH_M`] along each curb, none near a
//! junction or another road, none on a tree); a condition's seed decides which are taken and how
//! each car looks, and a render keeps only the cars near the camera and in view, so the cost per
//! frame follows the cars seen, not the size of the town.

use super::condition::Condition;
use super::light::Light;
use super::noise::hash;
use super::roads::Roads;
use super::scene::Tree;
use crate::map::geometry::{CameraPose, Vec2};

/// Size of a car, metres.
pub(crate) const CAR_LENGTH_M: f32 = 4.5;
pub(crate) const CAR_WIDTH_M: f32 = 1.8;
pub(crate) const CAR_HEIGHT_M: f32 = 1.5;
/// Height of the bonnet and boot, where the cabin begins.
const BODY_TOP_M: f32 = 0.95;
/// The cabin is shorter and narrower than the body, and sits this far toward the rear.
const CABIN_LENGTH_M: f32 = 2.4;
const CABIN_WIDTH_M: f32 = 1.6;
const CABIN_SHIFT_M: f32 = 0.35;
/// Below this height the side of a car is the dark space beneath it (between the wheels).
const UNDERBODY_M: f32 = 0.25;
/// Wheels: radius, and how far their centres are from the car's ends.
const WHEEL_RADIUS_M: f32 = 0.33;
const WHEEL_INSET_M: f32 = 0.8;
/// The windows span the cabin's side between these heights above its base, between pillars
/// this wide at the cabin's ends and middle.
const WINDOW_FROM_M: f32 = 0.06;
const WINDOW_TO_M: f32 = 0.47;
const PILLAR_M: f32 = 0.14;
/// Lamps on the front and back: their height band and how far in from the corners they reach.
const LAMP_Z: (f32, f32) = (0.55, 0.72);
const LAMP_WIDTH_M: f32 = 0.35;
const UNDERBODY: f32 = 0.09;
const TYRE: f32 = 0.05;
const LAMP: f32 = 0.72;
/// Paint brightnesses cars are drawn from: mostly dark and mid greys, one light one.
const PAINTS: [f32; 8] = [0.08, 0.11, 0.15, 0.19, 0.24, 0.30, 0.36, 0.55];
/// Brightness range of the windows (sky reflected in glass), lighter than most paint.
const GLASS: (f32, f32) = (0.40, 0.58);
/// Roofs and bonnets face the sky and look this much brighter than the paint on the sides.
const TOP_LIGHT: f32 = 1.2;

/// One slot every this many metres along a curb.
const SLOT_PITCH_M: f32 = 6.5;
/// A car's centre sits this far outside the lane's edge, so it stands half on the curb and
/// half on the road, clear of the lane's driving line.
const CURB_OFFSET_M: f32 = 0.1;
/// Slots keep this far from a junction's sidewalk corners (crossings, turning cars).
const JUNCTION_MARGIN_M: f32 = 3.0;
/// A street needs a sidewalk at least this wide for cars to park half on it.
const MIN_SIDEWALK_M: f32 = 1.0;
/// Trees keep this far from a car's outline.
const TREE_CLEARANCE_M: f32 = 0.3;
/// Slots per town at most, so a huge map cannot make the set-up slow.
const MAX_SLOTS: usize = 20_000;
/// A car moves this far either way along its slot from one condition to the next.
const JITTER_M: f32 = 0.6;
/// Cars further from the camera than this are not drawn (small and deep in the haze).
pub(crate) const VIEW_RANGE_M: f32 = 90.0;
/// No car stands within this much of the camera's line of sight straight ahead (either side)
/// over the first [`CORRIDOR_LENGTH_M`], nor on the camera itself.
const CORRIDOR_HALF_M: f32 = 0.5;
const CORRIDOR_LENGTH_M: f32 = 15.0;
/// Salts of the per-slot hashes, one per thing they decide.
const SALT_TAKEN: i32 = 1;
const SALT_JITTER: i32 = 2;
const SALT_PAINT: i32 = 3;
const SALT_GLASS: i32 = 4;
const SALT_FACING: i32 = 5;

/// Where a car can park: the middle of its place and the street's direction.
struct Slot {
    centre: Vec2,
    dir: Vec2,
}

/// Every parking slot of a town.
pub(crate) struct Slots(Vec<Slot>);

/// One parked car.
pub(crate) struct Car {
    pub centre: Vec2,
    /// Unit vector toward the front.
    pub axis: Vec2,
    paint: f32,
    glass: f32,
}

/// One box of a car (its body or its cabin).
pub(crate) struct Part {
    pub centre: Vec2,
    pub axis: Vec2,
    pub half: Vec2,
    pub z0: f32,
    pub z1: f32,
    cabin: bool,
}

/// Where a ray meets a part: entry and exit depth, the outward normal of the entry face, and
/// where on that face (metres from one end, and the face's length).
pub(crate) struct Crossing {
    pub t_in: f32,
    pub t_out: f32,
    pub normal: Vec2,
    pub u: f32,
    /// Whether the entry face is a long side (else the front or the back).
    pub long_side: bool,
}

impl Slots {
    pub fn new(roads: &Roads, trees: &[Tree]) -> Slots {
        let (lw, sw) = (roads.lane_width, roads.sidewalk_width);
        let mut slots = Vec::new();
        if sw < MIN_SIDEWALK_M || lw <= 0.0 {
            return Slots(slots);
        }
        let half_len = 0.5 * CAR_LENGTH_M;
        let corner = lw + sw + JUNCTION_MARGIN_M + half_len;
        for (i, s) in roads.segs.iter().enumerate() {
            let start = if s.shared_a { corner } else { half_len };
            let end = s.len - if s.shared_b { corner } else { half_len };
            let out = Vec2::new(-s.dir.y, s.dir.x);
            let mut along = start;
            while along <= end && slots.len() < MAX_SLOTS {
                for side in [1.0f32, -1.0] {
                    let centre = s.a.add(s.dir.scale(along)).add(out.scale(side * (lw + CURB_OFFSET_M)));
                    // Off every other road's lanes and sidewalks (junctions, corners, crossings).
                    let clear_of_roads =
                        roads.segs.iter().enumerate().all(|(j, o)| j == i || o.distance(centre) > lw + sw + half_len);
                    let clear_of_trees = trees.iter().all(|t| {
                        let (x, y) = local(t.pos, centre, s.dir);
                        x.abs() > half_len + TREE_CLEARANCE_M || y.abs() > 0.5 * CAR_WIDTH_M + TREE_CLEARANCE_M
                    });
                    if clear_of_roads && clear_of_trees {
                        slots.push(Slot { centre, dir: s.dir });
                    }
                }
                along += SLOT_PITCH_M;
            }
        }
        Slots(slots)
    }

    /// The cars `condition` parks near `camera`, of those that `in_view(centre, radius)` lets
    /// through.
    pub fn park(&self, condition: &Condition, camera: &CameraPose, in_view: impl Fn(Vec2, f32) -> bool) -> Vec<Car> {
        let density = condition.parked_cars;
        if density.is_nan() || density <= 0.0 {
            return Vec::new();
        }
        let seed = (condition.seed ^ (condition.seed >> 32)) as u32;
        let reach = 0.5 * Vec2::new(CAR_LENGTH_M, CAR_WIDTH_M).length();
        let fwd = Vec2::from_heading(camera.heading);
        let mut cars = Vec::new();
        for (i, slot) in self.0.iter().enumerate() {
            let roll = |salt: i32| hash(i as i32, salt, seed);
            if roll(SALT_TAKEN) >= density
                || slot.centre.sub(camera.position).length() > VIEW_RANGE_M
                || !in_view(slot.centre, reach)
            {
                continue;
            }
            let facing = if roll(SALT_FACING) < 0.5 { 1.0 } else { -1.0 };
            let car = Car {
                centre: slot.centre.add(slot.dir.scale((2.0 * roll(SALT_JITTER) - 1.0) * JITTER_M)),
                axis: slot.dir.scale(facing),
                paint: PAINTS[((roll(SALT_PAINT) * PAINTS.len() as f32) as usize).min(PAINTS.len() - 1)],
                glass: GLASS.0 + (GLASS.1 - GLASS.0) * roll(SALT_GLASS),
            };
            if !car.blocks(camera.position, fwd) {
                cars.push(car);
            }
        }
        cars
    }
}

/// `p` in the frame centred at `origin` with first axis `axis`: (along, to the left).
fn local(p: Vec2, origin: Vec2, axis: Vec2) -> (f32, f32) {
    let rel = p.sub(origin);
    (rel.dot(axis), axis.cross(rel))
}

impl Car {
    /// Whether the car stands on the camera or in the corridor straight ahead of it.
    fn blocks(&self, camera: Vec2, fwd: Vec2) -> bool {
        let right = Vec2::new(-fwd.y, fwd.x);
        let rel = self.centre.sub(camera);
        let (ahead, aside) = (rel.dot(fwd), rel.dot(right));
        // The car's half extents along and across the camera's view.
        let (c, s) = (self.axis.dot(fwd).abs(), self.axis.dot(right).abs());
        let (hl, hw) = (0.5 * CAR_LENGTH_M, 0.5 * CAR_WIDTH_M);
        let half_ahead = hl * c + hw * s;
        let half_aside = hl * s + hw * c;
        ahead + half_ahead > -CORRIDOR_HALF_M
            && ahead - half_ahead < CORRIDOR_LENGTH_M
            && aside.abs() < half_aside + CORRIDOR_HALF_M
    }

    /// Half extents of the whole car's footprint (along, across).
    pub fn half(&self) -> Vec2 {
        Vec2::new(0.5 * CAR_LENGTH_M, 0.5 * CAR_WIDTH_M)
    }

    /// The body and the cabin.
    pub fn parts(&self) -> [Part; 2] {
        let body =
            Part { centre: self.centre, axis: self.axis, half: self.half(), z0: 0.0, z1: BODY_TOP_M, cabin: false };
        let cabin = Part {
            centre: self.centre.sub(self.axis.scale(CABIN_SHIFT_M)),
            axis: self.axis,
            half: Vec2::new(0.5 * CABIN_LENGTH_M, 0.5 * CABIN_WIDTH_M),
            z0: BODY_TOP_M,
            z1: CAR_HEIGHT_M,
            cabin: true,
        };
        [body, cabin]
    }

    /// Brightness of the face of `part` that `hit` enters, `z` metres up.
    pub fn side(&self, part: &Part, hit: &Crossing, z: f32, light: &Light) -> f32 {
        let paint = self.paint * light.wall(hit.normal);
        let face_len = 2.0 * if hit.long_side { part.half.x } else { part.half.y };
        let u = hit.u;
        if part.cabin {
            let above_base = z - part.z0;
            let in_band = (WINDOW_FROM_M..WINDOW_TO_M).contains(&above_base);
            let pillar = u < PILLAR_M
                || u > face_len - PILLAR_M
                || (hit.long_side && (u - 0.5 * face_len).abs() < 0.5 * PILLAR_M);
            return if in_band && !pillar { self.glass * light.level } else { paint };
        }
        if hit.long_side {
            let wheel = |centre: f32| (u - centre).hypot(z - WHEEL_RADIUS_M) < WHEEL_RADIUS_M;
            if wheel(WHEEL_INSET_M) || wheel(face_len - WHEEL_INSET_M) {
                return TYRE * light.level;
            }
        } else if (LAMP_Z.0..LAMP_Z.1).contains(&z) && (u < LAMP_WIDTH_M || u > face_len - LAMP_WIDTH_M) {
            return LAMP * light.level;
        }
        if z < UNDERBODY_M {
            UNDERBODY * light.level
        } else {
            paint
        }
    }

    /// Brightness of the top of a part (roof, bonnet, boot).
    pub fn top(&self, light: &Light) -> f32 {
        (self.paint * TOP_LIGHT).min(1.0) * light.level
    }
}

impl Part {
    /// Slab test of the ray `p + t * d` against the part's footprint: where it enters and
    /// leaves, if it enters ahead of `p`.
    pub fn cross(&self, p: Vec2, d: Vec2) -> Option<Crossing> {
        let normal = Vec2::new(-self.axis.y, self.axis.x);
        let o = p.sub(self.centre);
        let (ox, oy, dx, dy) = (o.dot(self.axis), o.dot(normal), d.dot(self.axis), d.dot(normal));
        let (x_in, x_out) = super::view::slab(ox, dx, self.half.x)?;
        let (y_in, y_out) = super::view::slab(oy, dy, self.half.y)?;
        let (t_in, t_out) = (x_in.max(y_in), x_out.min(y_out));
        if t_in > t_out || t_in <= 0.0 {
            return None;
        }
        // Entering through an end face (x slab) or a long side (y slab).
        let crossing = if x_in > y_in {
            Crossing {
                t_in,
                t_out,
                normal: self.axis.scale(-dx.signum()),
                u: oy + t_in * dy + self.half.y,
                long_side: false,
            }
        } else {
            Crossing {
                t_in,
                t_out,
                normal: normal.scale(-dy.signum()),
                u: ox + t_in * dx + self.half.x,
                long_side: true,
            }
        };
        Some(crossing)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geometry::{RoadGeometry, RoadSegment};

    fn cross_roads() -> Roads {
        let seg = |ax, ay, bx, by| RoadSegment { a: Vec2::new(ax, ay), b: Vec2::new(bx, by) };
        let segments = vec![seg(0.0, 0.0, 100.0, 0.0), seg(100.0, 0.0, 200.0, 0.0), seg(100.0, 0.0, 100.0, 100.0)];
        Roads::new(&RoadGeometry { segments, lane_width: 3.5, sidewalk_width: 2.5 })
    }

    #[test]
    fn slots_line_the_curbs_and_keep_off_the_junction() {
        let roads = cross_roads();
        let slots = Slots::new(&roads, &[]);
        assert!(slots.0.len() > 60, "{} slots", slots.0.len());
        for s in &slots.0 {
            let lateral = roads.segs.iter().map(|g| g.distance(s.centre)).fold(f32::INFINITY, f32::min);
            assert!((lateral - 3.6).abs() < 1e-3, "half on the curb: {lateral}");
            assert!(s.centre.sub(Vec2::new(100.0, 0.0)).length() > 3.5 + 2.5 + 3.0, "{:?}", s.centre);
        }
        let narrow = Roads::new(&RoadGeometry { segments: vec![], lane_width: 3.5, sidewalk_width: 0.5 });
        assert_eq!(Slots::new(&narrow, &[]).0.len(), 0);
    }

    #[test]
    fn density_decides_how_many_park_and_none_blocks_the_camera() {
        let roads = cross_roads();
        let slots = Slots::new(&roads, &[]);
        // On the right lane of the first street, looking east toward the junction.
        let camera = CameraPose { position: Vec2::new(40.0, 1.75), heading: 0.0 };
        let count = |density: f32| {
            let c = Condition { parked_cars: density, seed: 9, ..Condition::reference() };
            slots.park(&c, &camera, |_, _| true).len()
        };
        assert_eq!(count(0.0), 0);
        assert!(count(0.3) < count(0.9), "{} {}", count(0.3), count(0.9));
        let c = Condition { parked_cars: 1.0, seed: 9, ..Condition::reference() };
        let fwd = Vec2::new(1.0, 0.0);
        for car in slots.park(&c, &camera, |_, _| true) {
            assert!(!car.blocks(camera.position, fwd));
            let (ahead, aside) = (car.centre.x - 40.0, car.centre.y - 1.75);
            assert!(!(ahead > -3.0 && ahead < 15.0 && aside.abs() < 0.9 + 0.5), "{:?}", car.centre);
        }
        // A camera on the curb itself gets no car on top of it.
        let on_curb = CameraPose { position: Vec2::new(40.0, 3.6), heading: 0.0 };
        assert!(slots
            .park(&c, &on_curb, |_, _| true)
            .iter()
            .all(|car| car.centre.sub(on_curb.position).length() > 2.0));
    }
}
