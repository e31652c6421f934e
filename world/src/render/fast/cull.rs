//! Which buildings each image column can possibly hit.
//!
//! The reference tests every building in view against every column's ray. A building's
//! footprint, clipped to what lies in front of the camera, spans a range of image columns; only
//! the columns in that range (widened by a margin far above any rounding error) can meet it, so
//! each column tests only those. The buildings a column keeps stay in the reference's order, so
//! the hits it finds, and their sort, are exactly the reference's.

use super::super::scene::Building;
use crate::map::geometry::Vec2;

/// Columns added on both sides of a building's projected range.
const MARGIN_COLUMNS: f32 = 2.0;
/// Footprints are clipped to points at least this far ahead (the reference ignores hits
/// nearer than 0.1 m).
const CLIP_AHEAD_M: f32 = 0.05;

/// The inclusive range of image columns whose rays may enter `b`, or `None` when none can.
pub(crate) fn columns(b: &Building, pos: Vec2, fwd: Vec2, right: Vec2, focal: f32, centre_x: f32, width: u32) -> Option<(u32, u32)> {
    let (u, v) = (b.axis.scale(b.half.x), b.normal().scale(b.half.y));
    let c = b.centre.sub(pos);
    let corners = [c.add(u).add(v), c.sub(u).add(v), c.sub(u).sub(v), c.add(u).sub(v)];
    // (ahead, aside) of each corner; clip the quadrilateral to `ahead >= CLIP_AHEAD_M`
    // (Sutherland-Hodgman against one line).
    let local = corners.map(|p| (p.dot(fwd), p.dot(right)));
    let mut clipped = [(0.0f32, 0.0f32); 8];
    let mut n = 0;
    for i in 0..4 {
        let (a, b) = (local[i], local[(i + 1) % 4]);
        let (a_in, b_in) = (a.0 >= CLIP_AHEAD_M, b.0 >= CLIP_AHEAD_M);
        if a_in {
            clipped[n] = a;
            n += 1;
        }
        if a_in != b_in {
            let s = (CLIP_AHEAD_M - a.0) / (b.0 - a.0);
            clipped[n] = (CLIP_AHEAD_M, a.1 + s * (b.1 - a.1));
            n += 1;
        }
    }
    if n == 0 {
        return None;
    }
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &(ahead, aside) in &clipped[..n] {
        let u = aside / ahead;
        lo = lo.min(u);
        hi = hi.max(u);
    }
    // Column x looks along u = (x + 0.5 - centre_x) / focal.
    let x0 = (lo * focal + centre_x - 0.5 - MARGIN_COLUMNS).floor();
    let x1 = (hi * focal + centre_x - 0.5 + MARGIN_COLUMNS).ceil();
    if !(x0 <= x1) || x1 < 0.0 || x0 > (width as f32 - 1.0) {
        // Not a number means something degenerate: keep every column rather than guess.
        return if x0.is_nan() || x1.is_nan() { Some((0, width.saturating_sub(1))) } else { None };
    }
    Some((x0.max(0.0) as u32, x1.min(width as f32 - 1.0) as u32))
}

/// Per-column lists of building indices, compressed: column `x` tests
/// `items[starts[x]..starts[x + 1]]`. Buffers are kept between views.
#[derive(Default)]
pub(crate) struct ColumnLists {
    pub starts: Vec<u32>,
    pub items: Vec<u32>,
    ranges: Vec<Option<(u32, u32)>>,
    fill: Vec<u32>,
}

impl ColumnLists {
    pub fn build(&mut self, ranges: impl Iterator<Item = Option<(u32, u32)>>, width: usize) {
        self.ranges.clear();
        self.ranges.extend(ranges);
        self.starts.clear();
        self.starts.resize(width + 1, 0);
        for &(a, b) in self.ranges.iter().flatten() {
            for x in a..=b {
                self.starts[x as usize + 1] += 1;
            }
        }
        for x in 0..width {
            self.starts[x + 1] += self.starts[x];
        }
        self.items.clear();
        self.items.resize(self.starts[width] as usize, 0);
        // Fill in building order, so every column's list keeps the reference's order.
        self.fill.clear();
        self.fill.extend_from_slice(&self.starts[..width]);
        let fill = &mut self.fill;
        for (i, r) in self.ranges.iter().enumerate() {
            if let Some((a, b)) = *r {
                for x in a..=b {
                    self.items[fill[x as usize] as usize] = i as u32;
                    fill[x as usize] += 1;
                }
            }
        }
    }

    pub fn of(&self, x: usize) -> &[u32] {
        &self.items[self.starts[x] as usize..self.starts[x + 1] as usize]
    }
}

/// Columns added on both sides of a circle's projected range.
const CIRCLE_MARGIN_COLUMNS: f64 = 2.0;

/// The inclusive range of image columns whose rays, as lines through the camera, pass within
/// `r` of `centre` in front of it, or `None` when none does: the shadow casters and the tree
/// crowns a column must test. A circle the camera is nearly inside, or anything degenerate,
/// keeps every column.
///
/// Why a line's cone in front is enough: every test this culls for (`Caster::span`,
/// `Blob::span`, `View::tree`) first drops an item whose centre lies farther than `r` from the
/// column's line, and then one whose centre lies more than `r` behind the camera along the ray
/// (the shadow spans' `near`, the tree's `along < 0.3`). A line through a circle in its backward
/// cone has its centre at least `sqrt(dist² - r²)` behind, more than `r` once `dist > 2r`.
pub(crate) fn circle_columns(centre: Vec2, r: f32, pos: Vec2, fwd: Vec2, right: Vec2, focal: f32, centre_x: f32, width: u32) -> Option<(u32, u32)> {
    use std::f64::consts::FRAC_PI_2;
    let all = Some((0, width.saturating_sub(1)));
    let rel = centre.sub(pos);
    let (ahead, aside) = (f64::from(rel.dot(fwd)), f64::from(rel.dot(right)));
    let (r, dist) = (f64::from(r), ahead.hypot(aside));
    if !(dist > 2.0 * r + 0.05) || !r.is_finite() {
        return all;
    }
    // The directions within `alpha` of the centre's, widened by a hair for rounding.
    let (theta, alpha) = (aside.atan2(ahead), (r / dist).asin() + 1e-4);
    let (lo, hi) = (theta - alpha, theta + alpha);
    if lo >= FRAC_PI_2 || hi <= -FRAC_PI_2 {
        return None;
    }
    let u_lo = if lo <= -FRAC_PI_2 + 1e-6 { f64::NEG_INFINITY } else { lo.tan() };
    let u_hi = if hi >= FRAC_PI_2 - 1e-6 { f64::INFINITY } else { hi.tan() };
    let centre_x = f64::from(centre_x);
    let x0 = (u_lo * f64::from(focal) + centre_x - 0.5 - CIRCLE_MARGIN_COLUMNS).floor();
    let x1 = (u_hi * f64::from(focal) + centre_x - 0.5 + CIRCLE_MARGIN_COLUMNS).ceil();
    if x0.is_nan() || x1.is_nan() {
        return all;
    }
    if x1 < 0.0 || x0 > f64::from(width) - 1.0 {
        return None;
    }
    Some((x0.max(0.0) as u32, x1.min(f64::from(width) - 1.0) as u32))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every column whose line of sight passes within `r` of a circle's centre, with the centre
    /// less than `r` behind the camera along the ray (what the culled tests keep), is in the
    /// circle's range: over circles near, far, beside and behind a camera, small and large.
    #[test]
    fn a_circles_columns_hold_every_column_the_tests_keep() {
        let (width, focal) = (691u32, 300.0f32);
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let (mut kept, mut culled) = (0usize, 0usize);
        for _ in 0..4000 {
            let heading = next() * std::f32::consts::TAU;
            let fwd = Vec2::new(heading.cos(), heading.sin());
            let right = Vec2::new(-fwd.y, fwd.x);
            let pos = Vec2::new(100.0 * next() - 50.0, 100.0 * next() - 50.0);
            let r = if next() < 0.5 { 0.05 + next() } else { 0.5 + 20.0 * next() };
            let centre = pos.add(Vec2::new(120.0 * next() - 60.0, 120.0 * next() - 60.0));
            let range = circle_columns(centre, r, pos, fwd, right, focal, 0.5 * width as f32, width);
            for x in 0..width {
                let d = fwd.add(right.scale((x as f32 + 0.5 - 0.5 * width as f32) / focal));
                let dn = d.normalized();
                let rel = centre.sub(pos);
                let keeps = dn.cross(rel).abs() <= r && rel.dot(dn) + r > 0.0;
                let inside = range.is_some_and(|(a, b)| (a..=b).contains(&x));
                assert!(!keeps || inside, "column {x} meets the circle at {centre:?} r {r} from {pos:?} heading {heading} but is outside {range:?}");
                if keeps {
                    kept += 1;
                } else if !inside {
                    culled += 1;
                }
            }
        }
        // The ranges do cull: most columns that meet no circle are left out.
        assert!(kept > 10_000 && culled > 1_000_000, "kept {kept}, culled {culled}");
    }
}
