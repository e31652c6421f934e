//! Each column's shadow spans, testing only the casters whose shadow can reach its ray.
//!
//! The reference (`View::shadow_spans`) tests every shadow in range against every column; a
//! caster's outline lies in a circle, and only the columns whose line of sight passes within it
//! can meet it ([`cull::circle_columns`]). A column's lists keep the reference's order, and it
//! runs the reference's own tests on them, so its spans are the reference's. The shadow factor
//! of a ground pixel no span touches is 1 exactly, so only the rows spans touch are worked out.

use super::super::shadow::RowSpans;
use super::super::view::{View, CONTACT_SHADOW, NEAREST_SHADOW_M};
use super::cull::{self, ColumnLists};
use crate::map::geometry::Vec2;

/// Per-column lists of the view's shadow casters (`View::shadows`), rebuilt per view.
#[derive(Default)]
pub(crate) struct CasterLists {
    boxes: ColumnLists,
    crowns: ColumnLists,
    contact: ColumnLists,
}

impl CasterLists {
    pub fn build(&mut self, view: &View) {
        let lens = view.lens;
        let cols = |c: Vec2, r: f32| cull::circle_columns(c, r, view.pos, view.fwd, view.right, lens.focal, lens.centre_x, lens.width);
        let w = lens.width as usize;
        let s = &view.shadows;
        self.boxes.build(s.boxes.iter().map(|c| cols(c.centre, c.radius)), w);
        self.crowns.build(s.crowns.iter().map(|c| cols(c.centre, c.reach)), w);
        self.contact.build(s.contact.iter().map(|c| cols(c.centre, c.radius)), w);
    }
}

/// `View::shadow_spans` for column `x`, whose ray is `d`, over the casters `lists` keeps for it.
#[inline(always)]
pub(crate) fn spans(view: &View, lists: &CasterLists, x: usize, d: Vec2, ground_to: f32, sun: &mut RowSpans, contact: &mut RowSpans) -> bool {
    sun.clear();
    contact.clear();
    let s = &view.shadows;
    if s.boxes.is_empty() && s.crowns.is_empty() && s.contact.is_empty() {
        return false;
    }
    let lens = view.lens;
    let dn = d.normalized();
    let far = ground_to * d.length();
    let rows = |(from, to): (f32, f32)| {
        let to = to.min(ground_to);
        (from < to).then(|| (lens.row_of(0.0, to), lens.row_of(0.0, from.max(NEAREST_SHADOW_M))))
    };
    let near = |c: Vec2, r: f32| {
        let along = c.sub(view.pos).dot(dn);
        along + r > 0.0 && along - r < far
    };
    for c in lists.boxes.of(x).iter().map(|&i| &s.boxes[i as usize]).filter(|c| near(c.centre, c.radius)) {
        if let Some((a, b)) = c.span(view.pos, d, dn).and_then(rows) {
            sun.push(a, b);
        }
    }
    for c in lists.crowns.of(x).iter().map(|&i| &s.crowns[i as usize]).filter(|c| near(c.centre, c.reach)) {
        if let Some((a, b)) = c.span(view.pos, d, dn).and_then(rows) {
            sun.push(a, b);
        }
    }
    for c in lists.contact.of(x).iter().map(|&i| &s.contact[i as usize]).filter(|c| near(c.centre, c.radius)) {
        if let Some((a, b)) = c.span(view.pos, d, dn).and_then(rows) {
            contact.push(a, b);
        }
    }
    sun.merge();
    contact.merge();
    !(sun.is_empty() && contact.is_empty())
}

/// Sets every factor of the ground rows (those from the horizon down) to 1, before the columns
/// write theirs: row by row, which is a fill, where a column's rows would be strided stores.
#[inline(always)]
pub(crate) fn clear(view: &View, shadow: &mut [f32]) {
    let s = &view.shadows;
    if s.boxes.is_empty() && s.crowns.is_empty() && s.contact.is_empty() {
        return;
    }
    let lens = view.lens;
    let first = lens.rows(lens.horizon, f32::INFINITY).start;
    shadow[first * lens.width as usize..].fill(1.0);
}

/// The shadow factors of column `x`'s ground `rows` into the row-major `shadow`, already 1
/// ([`clear`]): the reference's `(1 - depth * sun) * (1 - CONTACT_SHADOW * contact)` on the rows
/// a span touches; elsewhere both coverages are 0 and the product is 1.
#[inline(always)]
pub(crate) fn factors(sun_depth: f32, sun: &mut RowSpans, contact: &mut RowSpans, rows: std::ops::Range<usize>, x: usize, w: usize, shadow: &mut [f32]) {
    // A span [from, to) touches rows floor(from) <= y < ceil(to). Both lists are sorted and
    // merged; walking their row ranges in order of start, each row once, asks the coverages
    // about increasing rows, as they need.
    let clamp = |v: f32| v.clamp(rows.start as f32, rows.end as f32) as usize;
    let (mut i, mut j, mut next) = (0, 0, rows.start);
    loop {
        let (a, b) = (sun.spans().get(i).copied(), contact.spans().get(j).copied());
        let (from, to) = match (a, b) {
            (None, None) => break,
            (Some(a), Some(b)) if a.0 <= b.0 => {
                i += 1;
                a
            }
            (Some(a), None) => {
                i += 1;
                a
            }
            (_, Some(b)) => {
                j += 1;
                b
            }
        };
        let (lo, hi) = (clamp(from.floor()).max(next), clamp(to.ceil()));
        for y in lo..hi {
            shadow[y * w + x] = (1.0 - sun_depth * sun.coverage(y as f32)) * (1.0 - CONTACT_SHADOW * contact.coverage(y as f32));
        }
        next = next.max(hi);
    }
}
