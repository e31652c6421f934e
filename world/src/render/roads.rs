//! The road network prepared for rendering: clean segments, junction facts and a coarse grid.
//!
//! A ground pixel only needs the few segments near its ground point, so segments are binned into
//! square cells once per render call; a lookup is then one division and a slice.

use crate::map::geometry::{RoadGeometry, Vec2};

/// Endpoints closer than this are the same junction.
const JOIN_TOLERANCE_M: f32 = 0.5;
/// Upper bound on grid cells, so a huge or malformed map cannot exhaust memory.
const MAX_CELLS: usize = 1 << 16;
const MAX_CELLS_PER_SIDE: f32 = 4096.0;

/// One drawable road segment.
pub(crate) struct Seg {
    pub a: Vec2,
    pub b: Vec2,
    /// Unit vector from `a` to `b`.
    pub dir: Vec2,
    pub len: f32,
    /// Whether another segment ends at `a` / `b` (a junction or corner is there).
    pub shared_a: bool,
    pub shared_b: bool,
    /// Whether at least two other segments end at `a` / `b`, so traffic has to stop there.
    pub stop_a: bool,
    pub stop_b: bool,
}

impl Seg {
    /// Position along the segment from `a`, and signed distance to the right of it.
    pub fn local(&self, p: Vec2) -> (f32, f32) {
        let rel = p.sub(self.a);
        (rel.dot(self.dir), self.dir.cross(rel))
    }

    /// Distance from `p` to the centreline.
    pub fn distance(&self, p: Vec2) -> f32 {
        let (along, lat) = self.local(p);
        let beyond = if along < 0.0 {
            -along
        } else if along > self.len {
            along - self.len
        } else {
            0.0
        };
        beyond.hypot(lat)
    }
}

/// All segments plus the grid that finds the ones near a point.
pub(crate) struct Roads {
    pub segs: Vec<Seg>,
    pub lane_width: f32,
    pub sidewalk_width: f32,
    pub(crate) grid: Grid,
}

pub(crate) struct Grid {
    pub(crate) origin: Vec2,
    pub(crate) cell: f32,
    pub(crate) nx: usize,
    pub(crate) ny: usize,
    /// `items[starts[c]..starts[c + 1]]` are the segments touching cell `c`.
    pub(crate) starts: Vec<u32>,
    pub(crate) items: Vec<u32>,
}

impl Roads {
    pub fn new(geom: &RoadGeometry) -> Roads {
        let finite_pos = |v: f32| if v.is_finite() { v.max(0.0) } else { 0.0 };
        let lane_width = finite_pos(geom.lane_width);
        let sidewalk_width = finite_pos(geom.sidewalk_width);
        let ends: Vec<(Vec2, Vec2)> = geom
            .segments
            .iter()
            .filter(|s| {
                let ok = [s.a.x, s.a.y, s.b.x, s.b.y].iter().all(|v| v.is_finite());
                ok && s.b.sub(s.a).length() > 1e-3
            })
            .map(|s| (s.a, s.b))
            .collect();
        let degree = |p: Vec2| {
            ends.iter()
                .map(|&(a, b)| {
                    usize::from(a.sub(p).length() < JOIN_TOLERANCE_M)
                        + usize::from(b.sub(p).length() < JOIN_TOLERANCE_M)
                })
                .sum::<usize>()
        };
        let segs: Vec<Seg> = ends
            .iter()
            .map(|&(a, b)| {
                let (da, db) = (degree(a), degree(b));
                Seg {
                    a,
                    b,
                    dir: b.sub(a).normalized(),
                    len: b.sub(a).length(),
                    shared_a: da >= 2,
                    shared_b: db >= 2,
                    stop_a: da >= 3,
                    stop_b: db >= 3,
                }
            })
            .collect();
        let reach = lane_width + sidewalk_width + 1.0;
        let grid = Grid::new(&segs, reach);
        Roads { segs, lane_width, sidewalk_width, grid }
    }

    /// Indices of the segments whose road or sidewalk may cover `p`.
    pub fn near(&self, p: Vec2) -> &[u32] {
        self.grid.at(p)
    }

    /// Axis-aligned bounds of all segment endpoints, if there are any.
    pub fn bounds(&self) -> Option<(Vec2, Vec2)> {
        bounds(self.segs.iter().flat_map(|s| [s.a, s.b]))
    }

    /// Distance from `p` to the nearest centreline (infinite without roads).
    pub fn distance(&self, p: Vec2) -> f32 {
        self.segs.iter().map(|s| s.distance(p)).fold(f32::INFINITY, f32::min)
    }

    /// Direction of the segment nearest to `p` (east without roads).
    pub fn nearest_dir(&self, p: Vec2) -> Vec2 {
        self.segs.iter().min_by(|x, y| x.distance(p).total_cmp(&y.distance(p))).map_or(Vec2::new(1.0, 0.0), |s| s.dir)
    }
}

/// Axis-aligned bounds of some points, if there are any.
pub(crate) fn bounds(points: impl Iterator<Item = Vec2>) -> Option<(Vec2, Vec2)> {
    points.fold(None, |acc, p| {
        let (lo, hi) = acc.unwrap_or((p, p));
        Some((Vec2::new(lo.x.min(p.x), lo.y.min(p.y)), Vec2::new(hi.x.max(p.x), hi.y.max(p.y))))
    })
}

impl Grid {
    fn new(segs: &[Seg], reach: f32) -> Grid {
        let Some((lo, hi)) = bounds(segs.iter().flat_map(|s| [s.a, s.b])) else {
            return Grid { origin: Vec2::new(0.0, 0.0), cell: 1.0, nx: 0, ny: 0, starts: vec![0], items: vec![] };
        };
        let origin = Vec2::new(lo.x - reach, lo.y - reach);
        let (w, h) = (hi.x - lo.x + 2.0 * reach, hi.y - lo.y + 2.0 * reach);
        // Cells about 4 m across, coarser only when the map is huge or very elongated.
        let cell = 4.0f32.max((w * h / MAX_CELLS as f32).sqrt()).max(w.max(h) / MAX_CELLS_PER_SIDE);
        let nx = ((w / cell).ceil() as usize).max(1);
        let ny = ((h / cell).ceil() as usize).max(1);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        for (i, s) in segs.iter().enumerate() {
            let x0 = ((s.a.x.min(s.b.x) - reach - origin.x) / cell).floor().max(0.0) as usize;
            let x1 = ((s.a.x.max(s.b.x) + reach - origin.x) / cell).floor() as usize;
            let y0 = ((s.a.y.min(s.b.y) - reach - origin.y) / cell).floor().max(0.0) as usize;
            let y1 = ((s.a.y.max(s.b.y) + reach - origin.y) / cell).floor() as usize;
            for cy in y0..=y1.min(ny - 1) {
                for cx in x0..=x1.min(nx - 1) {
                    let centre = Vec2::new(origin.x + (cx as f32 + 0.5) * cell, origin.y + (cy as f32 + 0.5) * cell);
                    // Half a cell diagonal plus the reach bounds what the cell can see.
                    if s.distance(centre) <= reach + cell * std::f32::consts::FRAC_1_SQRT_2 {
                        lists[cy * nx + cx].push(i as u32);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut items = Vec::new();
        starts.push(0);
        for l in &lists {
            items.extend_from_slice(l);
            starts.push(items.len() as u32);
        }
        Grid { origin, cell, nx, ny, starts, items }
    }

    fn at(&self, p: Vec2) -> &[u32] {
        let fx = (p.x - self.origin.x) / self.cell;
        let fy = (p.y - self.origin.y) / self.cell;
        // Written so NaN fails too; truncation is flooring once the ratios are non-negative.
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f32 && fy < self.ny as f32) {
            return &[];
        }
        let c = (fy as usize).min(self.ny - 1) * self.nx + (fx as usize).min(self.nx - 1);
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geometry::RoadSegment;

    fn seg(ax: f32, ay: f32, bx: f32, by: f32) -> RoadSegment {
        RoadSegment { a: Vec2::new(ax, ay), b: Vec2::new(bx, by) }
    }

    #[test]
    fn junction_degrees_and_grid_lookup() {
        let geom = RoadGeometry {
            segments: vec![
                seg(0.0, 0.0, 50.0, 0.0),
                seg(50.0, 0.0, 100.0, 0.0),
                seg(50.0, 0.0, 50.0, 50.0),
                seg(9.0, 9.0, 9.0, 9.0),
            ],
            lane_width: 3.5,
            sidewalk_width: 2.5,
        };
        let roads = Roads::new(&geom);
        assert_eq!(roads.segs.len(), 3, "the zero-length segment is dropped");
        assert!(!roads.segs[0].shared_a && roads.segs[0].shared_b && roads.segs[0].stop_b);
        assert!(roads.near(Vec2::new(25.0, 2.0)).contains(&0));
        assert!(roads.near(Vec2::new(25.0, 30.0)).is_empty());
        assert!(roads.near(Vec2::new(f32::NAN, 0.0)).is_empty());
        assert_eq!(roads.distance(Vec2::new(25.0, -4.0)), 4.0);
    }
}
