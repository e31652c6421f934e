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
pub(crate) fn columns(b: &Building, pos: Vec2, fwd: Vec2, right: Vec2, focal: f32, width: u32) -> Option<(u32, u32)> {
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
    // Column x looks along u = (x + 0.5 - width / 2) / focal.
    let half = 0.5 * width as f32;
    let x0 = (lo * focal + half - 0.5 - MARGIN_COLUMNS).floor();
    let x1 = (hi * focal + half - 0.5 + MARGIN_COLUMNS).ceil();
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
