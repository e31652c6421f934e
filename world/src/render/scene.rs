//! Procedural city furniture: building footprints and street trees, placed once per render call.
//!
//! Buildings first line every street (a frontage pass along both sides of each segment, aligned
//! with it, so streets look built-up), then a fill pass drops larger blocks anywhere left free in
//! a box somewhat larger than the network, so views looking out of town still meet a skyline.
//! Every building draws its own height, brightness and window grid from the seeded generator;
//! that per-building variation is what makes otherwise symmetric junctions look different.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::roads::{Roads, Seg};
use crate::map::geometry::Vec2;

/// Free space between a building and the outer edge of a sidewalk, metres.
const CLEARANCE_MARGIN: f32 = 1.0;
/// Free space between two buildings, metres.
const BUILDING_GAP: f32 = 0.5;
/// The fill pass reaches this far beyond the road network, metres.
const OUTSKIRTS: f32 = 45.0;
/// Caps that keep a huge map's render time bounded.
const MAX_BUILDINGS: usize = 1500;
const MAX_FILL_ATTEMPTS: usize = 4000;
const MAX_TREES: usize = 1500;
/// Placement steps along one side of one segment; steps are at least 2 m, so this covers
/// segments of several kilometres and stops loops on absurd ones.
const MAX_STEPS_PER_SIDE: usize = 2000;

/// A box-shaped building standing on a rotated rectangle.
pub(crate) struct Building {
    pub centre: Vec2,
    /// Unit vector of the footprint's first axis.
    pub axis: Vec2,
    /// Half extents along `axis` and along its right normal.
    pub half: Vec2,
    pub height: f32,
    /// Wall brightness before lighting, `[0, 1]`.
    pub facade: f32,
    /// Window brightness, `[0, 1]`.
    pub glass: f32,
    pub floor_height: f32,
    /// Horizontal window period along a wall.
    pub bay: f32,
    /// Fractions of a bay / a floor that are window.
    pub window_u: f32,
    pub window_v: f32,
    pub id: u32,
}

/// A street tree: a trunk under a round crown.
pub(crate) struct Tree {
    pub pos: Vec2,
    pub radius: f32,
    /// Height of the crown's centre.
    pub crown_z: f32,
    pub shade: f32,
    pub id: u32,
}

#[derive(Default)]
pub(crate) struct Scene {
    pub buildings: Vec<Building>,
    pub trees: Vec<Tree>,
}

impl Building {
    pub fn normal(&self) -> Vec2 {
        Vec2::new(-self.axis.y, self.axis.x)
    }

    fn corners(&self) -> [Vec2; 4] {
        let (u, v) = (self.axis.scale(self.half.x), self.normal().scale(self.half.y));
        let c = self.centre;
        [c.add(u).add(v), c.sub(u).add(v), c.sub(u).sub(v), c.add(u).sub(v)]
    }

    fn contains(&self, p: Vec2) -> bool {
        let d = p.sub(self.centre);
        d.dot(self.axis).abs() <= self.half.x && d.dot(self.normal()).abs() <= self.half.y
    }

    /// Separating-axis test of two footprints grown by `gap`.
    fn overlaps(&self, o: &Building, gap: f32) -> bool {
        let d = o.centre.sub(self.centre);
        let extent =
            |b: &Building, axis: Vec2| b.half.x * b.axis.dot(axis).abs() + b.half.y * b.normal().dot(axis).abs();
        [self.axis, self.normal(), o.axis, o.normal()]
            .iter()
            .all(|&axis| d.dot(axis).abs() < extent(self, axis) + extent(o, axis) + gap)
    }

    fn distance_to(&self, s: &Seg) -> f32 {
        if self.contains(s.a) || self.contains(s.b) {
            return 0.0;
        }
        let c = self.corners();
        (0..4).map(|i| segment_distance(c[i], c[(i + 1) % 4], s.a, s.b)).fold(f32::INFINITY, f32::min)
    }
}

fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b.sub(a);
    let t = (p.sub(a).dot(ab) / ab.dot(ab).max(1e-12)).clamp(0.0, 1.0);
    p.sub(a.add(ab.scale(t))).length()
}

fn segment_distance(p0: Vec2, p1: Vec2, q0: Vec2, q1: Vec2) -> f32 {
    let side = |a: Vec2, b: Vec2, c: Vec2| b.sub(a).cross(c.sub(a));
    let crosses = side(p0, p1, q0) * side(p0, p1, q1) <= 0.0 && side(q0, q1, p0) * side(q0, q1, p1) <= 0.0;
    if crosses {
        return 0.0;
    }
    point_segment_distance(p0, q0, q1)
        .min(point_segment_distance(p1, q0, q1))
        .min(point_segment_distance(q0, p0, p1))
        .min(point_segment_distance(q1, p0, p1))
}

impl Scene {
    pub fn build(roads: &Roads, seed: u64) -> Scene {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let Some((lo, hi)) = roads.bounds() else {
            return Scene::default();
        };
        let trees = place_trees(roads, &mut rng);
        let mut placer = Placer { roads, buildings: Vec::new() };
        placer.frontage(&mut rng);
        placer.fill(&mut rng, lo, hi);
        Scene { buildings: placer.buildings, trees }
    }
}

struct Placer<'a> {
    roads: &'a Roads,
    buildings: Vec<Building>,
}

impl Placer<'_> {
    fn clearance(&self) -> f32 {
        self.roads.lane_width + self.roads.sidewalk_width + CLEARANCE_MARGIN
    }

    /// Adds `b` when it keeps clear of every road and every building placed so far.
    fn try_add(&mut self, b: Building) -> bool {
        let clear = self.clearance();
        let fits = self.buildings.len() < MAX_BUILDINGS
            && self.roads.segs.iter().all(|s| b.distance_to(s) > clear)
            && !self.buildings.iter().any(|o| o.overlaps(&b, BUILDING_GAP));
        if fits {
            self.buildings.push(b);
        }
        fits
    }

    fn frontage(&mut self, rng: &mut ChaCha8Rng) {
        let clear = self.clearance();
        for s in &self.roads.segs {
            for side in [1.0f32, -1.0] {
                let out = Vec2::new(-s.dir.y, s.dir.x).scale(side);
                let mut cursor = -clear - rng.random_range(0.0..6.0);
                for _ in 0..MAX_STEPS_PER_SIDE {
                    if cursor >= s.len + clear || self.buildings.len() >= MAX_BUILDINGS {
                        break;
                    }
                    let (width, depth) = (rng.random_range(8.0..22.0), rng.random_range(8.0..18.0));
                    let setback = rng.random_range(0.3..3.0);
                    let height = 5.0 + 25.0 * rng.random::<f32>().powi(2);
                    let mut placed = None;
                    for shrink in [1.0f32, 0.7, 0.45] {
                        let (w, d) = (width * shrink, depth * shrink.max(0.6));
                        let centre = s.a.add(s.dir.scale(cursor + 0.5 * w)).add(out.scale(clear + setback + 0.5 * d));
                        let b = styled(rng, centre, s.dir, Vec2::new(0.5 * w, 0.5 * d), height, self.buildings.len());
                        if self.try_add(b) {
                            placed = Some(w);
                            break;
                        }
                    }
                    cursor += match placed {
                        Some(w) if rng.random_bool(0.15) => w + rng.random_range(5.0..10.0),
                        Some(w) => w + rng.random_range(0.5..3.0),
                        None => 2.0,
                    };
                }
            }
        }
    }

    fn fill(&mut self, rng: &mut ChaCha8Rng, lo: Vec2, hi: Vec2) {
        let (x0, y0) = (lo.x - OUTSKIRTS, lo.y - OUTSKIRTS);
        let (w, h) = (hi.x - lo.x + 2.0 * OUTSKIRTS, hi.y - lo.y + 2.0 * OUTSKIRTS);
        let attempts = ((w * h / 30.0) as usize).min(MAX_FILL_ATTEMPTS);
        for _ in 0..attempts {
            let centre = Vec2::new(x0 + w * rng.random::<f32>(), y0 + h * rng.random::<f32>());
            let half = Vec2::new(rng.random_range(5.0..14.0), rng.random_range(5.0..14.0));
            let height = rng.random_range(8.0..32.0);
            let b = styled(rng, centre, self.roads.nearest_dir(centre), half, height, self.buildings.len());
            self.try_add(b);
        }
    }
}

fn styled(rng: &mut ChaCha8Rng, centre: Vec2, axis: Vec2, half: Vec2, height: f32, id: usize) -> Building {
    let facade = rng.random_range(0.35..0.85);
    // Glass contrasts with the wall: dark panes on light walls, pale reflections on dark ones.
    let glass = if facade > 0.5 { rng.random_range(0.12..0.32) } else { rng.random_range(0.6..0.8) };
    Building {
        centre,
        axis,
        half,
        height,
        facade,
        glass,
        floor_height: rng.random_range(2.9..3.8),
        bay: rng.random_range(2.2..4.5),
        window_u: rng.random_range(0.35..0.7),
        window_v: rng.random_range(0.35..0.6),
        id: id as u32,
    }
}

fn place_trees(roads: &Roads, rng: &mut ChaCha8Rng) -> Vec<Tree> {
    let (lw, sw) = (roads.lane_width, roads.sidewalk_width);
    let mut trees = Vec::new();
    for s in &roads.segs {
        for side in [1.0f32, -1.0] {
            let out = Vec2::new(-s.dir.y, s.dir.x).scale(side);
            let keep_off = |shared: bool| if shared { lw + sw + 2.0 } else { 2.0 };
            let end = s.len - keep_off(s.shared_b);
            let mut along = keep_off(s.shared_a) + rng.random_range(0.0..4.0);
            for _ in 0..MAX_STEPS_PER_SIDE {
                if along >= end || trees.len() >= MAX_TREES {
                    break;
                }
                let pos = s.a.add(s.dir.scale(along)).add(out.scale(lw + sw - 0.6));
                if rng.random_bool(0.6) && roads.distance(pos) > lw + 0.5 {
                    trees.push(Tree {
                        pos,
                        radius: rng.random_range(1.3..2.3),
                        crown_z: rng.random_range(3.2..5.0),
                        shade: rng.random_range(0.2..0.34),
                        id: trees.len() as u32,
                    });
                }
                along += rng.random_range(7.0..13.0);
            }
        }
    }
    trees
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geometry::{RoadGeometry, RoadSegment};

    #[test]
    fn buildings_keep_clear_of_roads_and_each_other() {
        let segments = vec![
            RoadSegment { a: Vec2::new(0.0, 0.0), b: Vec2::new(60.0, 0.0) },
            RoadSegment { a: Vec2::new(60.0, 0.0), b: Vec2::new(60.0, 60.0) },
        ];
        let roads = Roads::new(&RoadGeometry { segments, lane_width: 3.5, sidewalk_width: 2.5 });
        let scene = Scene::build(&roads, 3);
        assert!(scene.buildings.len() > 20, "{} buildings", scene.buildings.len());
        assert!(!scene.trees.is_empty());
        for (i, b) in scene.buildings.iter().enumerate() {
            assert!(roads.segs.iter().all(|s| b.distance_to(s) > 7.0));
            assert!(scene.buildings[..i].iter().all(|o| !o.overlaps(b, 0.0)));
        }
    }

    #[test]
    fn no_roads_means_an_empty_scene() {
        let roads = Roads::new(&RoadGeometry { segments: vec![], lane_width: 3.5, sidewalk_width: 2.5 });
        let scene = Scene::build(&roads, 1);
        assert!(scene.buildings.is_empty() && scene.trees.is_empty());
    }
}
