//! Shadows on the ground, found per image column instead of per pixel.
//!
//! The shadow a box throws on flat ground is its footprint swept along the sun's offset: a
//! convex outline bounded by three pairs of parallel lines (the footprint's two axes, widened by
//! the offset, and the two lines along the offset that touch the footprint). A column's ground
//! ray crosses it in one interval of depth, three slab tests away. A tree crown's shadow is an
//! ellipse stretched away from the sun. The intervals become spans of image rows, merged, and
//! each ground pixel darkens by how much of its height they cover, so shadow edges across the
//! ray stay smooth.

use crate::map::geometry::Vec2;

/// Below this length a shadow offset has no direction of its own (sun near the zenith).
const MIN_OFFSET_M: f32 = 1e-3;
/// Directions closer than this to parallel to a slab count as parallel.
const PARALLEL: f32 = 1e-9;

/// The shadow of one box on the ground.
pub(crate) struct Caster {
    pub centre: Vec2,
    /// The outline is where `|(q - centre) . axis| <= half` for all three `(axis, half)`.
    slabs: [(Vec2, f32); 3],
    /// A circle about `centre` of this radius holds the outline.
    pub radius: f32,
}

impl Caster {
    /// The shadow of a box `height` tall on the rectangle at `centre` with unit `axis` and half
    /// extents `half` (along `axis` and its normal), whose top is offset by `per_metre * height`,
    /// at most `max_len` metres.
    pub fn boxed(centre: Vec2, axis: Vec2, half: Vec2, height: f32, per_metre: Vec2, max_len: f32) -> Caster {
        let mut offset = per_metre.scale(height);
        let len = offset.length();
        if len > max_len {
            offset = offset.scale(max_len / len);
        }
        let normal = Vec2::new(-axis.y, axis.x);
        let len = offset.length();
        let across = if len > MIN_OFFSET_M { Vec2::new(-offset.y, offset.x).scale(1.0 / len) } else { axis };
        let across_half = half.x * across.dot(axis).abs() + half.y * across.dot(normal).abs();
        Caster {
            centre: centre.add(offset.scale(0.5)),
            slabs: [
                (axis, half.x + 0.5 * offset.dot(axis).abs()),
                (normal, half.y + 0.5 * offset.dot(normal).abs()),
                (across, across_half),
            ],
            radius: half.length() + 0.5 * len,
        }
    }

    /// The forward depths `(from, to)` over which the ray `p + t * d` (from `t = 0`) is inside
    /// the outline; `dn` is `d` normalised.
    pub fn span(&self, p: Vec2, d: Vec2, dn: Vec2) -> Option<(f32, f32)> {
        let rel = self.centre.sub(p);
        if dn.cross(rel).abs() > self.radius {
            return None;
        }
        let (mut lo, mut hi) = (0.0f32, f32::INFINITY);
        for &(axis, half) in &self.slabs {
            let (o, da) = (rel.dot(axis), d.dot(axis));
            if da.abs() < PARALLEL {
                if o.abs() > half {
                    return None;
                }
                continue;
            }
            let (t1, t2) = ((o - half) / da, (o + half) / da);
            lo = lo.max(t1.min(t2));
            hi = hi.min(t1.max(t2));
        }
        (lo < hi).then_some((lo, hi))
    }
}

/// The shadow of a round tree crown: an ellipse on the ground.
pub(crate) struct Blob {
    pub centre: Vec2,
    /// Unit vector of the long axis (toward the sun) and the stretch along it.
    toward_sun: Vec2,
    inv_stretch: f32,
    radius: f32,
    /// A circle about `centre` of this radius holds the ellipse.
    pub reach: f32,
}

impl Blob {
    /// The shadow of a sphere of `radius` whose centre's shadow falls at `centre`, for a sun
    /// in the direction `toward_sun` that stretches round shadows by `stretch`.
    pub fn crown(centre: Vec2, radius: f32, toward_sun: Vec2, stretch: f32) -> Blob {
        Blob { centre, toward_sun, inv_stretch: 1.0 / stretch.max(1.0), radius, reach: radius * stretch.max(1.0) }
    }

    /// Like [`Caster::span`].
    pub fn span(&self, p: Vec2, d: Vec2, dn: Vec2) -> Option<(f32, f32)> {
        let rel = self.centre.sub(p);
        if dn.cross(rel).abs() > self.reach {
            return None;
        }
        // In coordinates where the ellipse is a circle: squeeze the sun-ward component.
        let s = self.toward_sun;
        let squeeze = |v: Vec2| Vec2::new(v.dot(s) * self.inv_stretch, s.cross(v));
        let (c, dd) = (squeeze(rel), squeeze(d));
        let a = dd.dot(dd);
        let b = dd.dot(c);
        let disc = b * b - a * (c.dot(c) - self.radius * self.radius);
        if disc <= 0.0 || a <= 0.0 {
            return None;
        }
        let root = disc.sqrt();
        let (lo, hi) = ((b - root) / a, (b + root) / a);
        (hi > 0.0).then_some((lo.max(0.0), hi))
    }
}

/// Spans of image rows `[from, to)` in one column, for one kind of shadow.
#[derive(Default)]
pub(crate) struct RowSpans {
    spans: Vec<(f32, f32)>,
    /// First span that may still cover the rows asked about next.
    next: usize,
}

impl RowSpans {
    pub fn clear(&mut self) {
        self.spans.clear();
        self.next = 0;
    }

    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// The spans, `(from, to)`; sorted and disjoint after [`RowSpans::merge`].
    pub fn spans(&self) -> &[(f32, f32)] {
        &self.spans
    }

    pub fn push(&mut self, from: f32, to: f32) {
        if to > from {
            self.spans.push((from, to));
        }
    }

    /// Sorts and merges overlapping spans, so coverage never counts a row twice.
    pub fn merge(&mut self) {
        self.spans.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let mut out = 0;
        for i in 0..self.spans.len() {
            let s = self.spans[i];
            if out > 0 && s.0 <= self.spans[out - 1].1 {
                self.spans[out - 1].1 = self.spans[out - 1].1.max(s.1);
            } else {
                self.spans[out] = s;
                out += 1;
            }
        }
        self.spans.truncate(out);
        self.next = 0;
    }

    /// How much of row `y` (the pixel `[y, y + 1)`) the spans cover, 0 to 1. Rows must be asked
    /// about in increasing order after [`RowSpans::merge`].
    pub fn coverage(&mut self, y: f32) -> f32 {
        while self.next < self.spans.len() && self.spans[self.next].1 <= y {
            self.next += 1;
        }
        let mut covered = 0.0;
        for &(from, to) in &self.spans[self.next..] {
            if from >= y + 1.0 {
                break;
            }
            covered += to.min(y + 1.0) - from.max(y);
        }
        covered.min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_shadow_is_its_footprint_swept_away_from_the_sun() {
        // A 2 m x 2 m box at the origin, 10 m tall, sun in the west at 45 degrees: the shadow
        // runs from x = -1 to x = 11 over y in [-1, 1].
        let c = Caster::boxed(
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            10.0,
            Vec2::new(1.0, 0.0),
            100.0,
        );
        let along_x = c.span(Vec2::new(-5.0, 0.5), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0)).unwrap();
        assert!((along_x.0 - 4.0).abs() < 1e-4 && (along_x.1 - 16.0).abs() < 1e-4, "{along_x:?}");
        let across = c.span(Vec2::new(8.0, -5.0), Vec2::new(0.0, 1.0), Vec2::new(0.0, 1.0)).unwrap();
        assert!((across.0 - 4.0).abs() < 1e-4 && (across.1 - 6.0).abs() < 1e-4, "{across:?}");
        assert!(c.span(Vec2::new(12.0, -5.0), Vec2::new(0.0, 1.0), Vec2::new(0.0, 1.0)).is_none());
        // Diagonal sun: the sweep's side lines bound it (the corner (11, -1) + (.., ..) is out).
        let d = Caster::boxed(
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            10.0,
            Vec2::new(std::f32::consts::FRAC_1_SQRT_2, std::f32::consts::FRAC_1_SQRT_2),
            100.0,
        );
        assert!(d
            .span(Vec2::new(7.0, -20.0), Vec2::new(0.0, 1.0), Vec2::new(0.0, 1.0))
            .is_some_and(|(a, b)| a > 20.0 && b < 30.0));
    }

    #[test]
    fn row_spans_merge_and_cover_fractions_of_rows() {
        let mut r = RowSpans::default();
        r.push(10.5, 12.0);
        r.push(3.0, 4.25);
        r.push(11.0, 13.0);
        r.merge();
        assert_eq!(r.spans, vec![(3.0, 4.25), (10.5, 13.0)]);
        let got: Vec<f32> = [2.0, 3.0, 4.0, 10.0, 11.0, 12.0, 13.0].iter().map(|&y| r.coverage(y)).collect();
        assert_eq!(got, vec![0.0, 1.0, 0.25, 0.5, 1.0, 1.0, 0.0]);
    }

    #[test]
    fn a_crown_shadow_is_stretched_away_from_a_low_sun() {
        let b = Blob::crown(Vec2::new(-8.0, 0.0), 1.0, Vec2::new(1.0, 0.0), 3.0);
        // Centre at x = -8, half-length 3 along x, radius 1 across.
        let along = b.span(Vec2::new(-20.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0)).unwrap();
        assert!((along.0 - 9.0).abs() < 1e-3 && (along.1 - 15.0).abs() < 1e-3, "{along:?}");
        assert!(b.span(Vec2::new(-8.0, -5.0), Vec2::new(0.0, 1.0), Vec2::new(0.0, 1.0)).is_some_and(|(a, b)| (b
            - a
            - 2.0)
            .abs()
            < 1e-3));
    }
}
