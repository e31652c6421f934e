//! The ground shaded exactly at a fraction of its pixels and interpolated at the rest, where
//! exact neighbours say that is safe ([`GroundShading::Interpolated`](super::GroundShading)).
//!
//! Ground brightness before light varies slowly almost everywhere: asphalt, sidewalk and verge
//! carry a smooth value noise with features half a metre across or larger, and a pixel covers a
//! centimetre near the camera and a few decimetres far off. Its edges (lane paint, curbs, road
//! borders, dash ends) are where it jumps. So the pass works coarse to fine, like an adaptive
//! subdivision: every [`SPACING`]-th pixel of every `SPACING`-th row (counted from the bottom
//! row) is shaded exactly; then, halving the distance each time, first along those rows and then
//! between them, a pixel midway between two finished ones is their mean when the two agree
//! within [`TOLERANCE`] (in brightness and in gloss), and is shaded exactly when they do not.
//! Light, shadows, the wet mirror and fog then go on every pixel as on the exact path (the fog's
//! exponential from a lane-wise polynomial), so shadow edges and reflections stay sharp.
//!
//! What this changes, measured over 1000 drawn views by `bench render`, is in
//! docs/performance.md. A feature that lies entirely between two agreeing pixels (a painted line
//! or a sidewalk seam narrower than the spacing, far away) is lost: that is where the few pixels
//! off by more than 8 grey levels are.

use super::ground::{self, spans, Buffers, Ground};
use super::lanes::L;
use super::tables::Row;

/// Largest difference between the two neighbours of a pixel for it to be their mean, in the
/// finished picture's brightness (0 to 1): 4 grey levels, above what the ground noise changes
/// over [`SPACING`] pixels near the camera at full light, far below any edge of paint, curb or
/// road. Before light and fog, a row's tolerance is this divided by what they leave of a
/// difference there ([`row_tolerance`]).
pub(crate) const TOLERANCE: f32 = 4.0 / 255.0;

/// The per-view surfaces the sparse pass keeps besides the picture's buffers.
pub(crate) struct Surfaces<'s> {
    /// Brightness before light and gloss of every ground pixel, row-major.
    pub value: &'s mut [f32],
    pub gloss: &'s mut [f32],
    /// Columns waiting to be shaded exactly.
    pub list: &'s mut Vec<usize>,
    /// Ground pixels shaded exactly, and all ground pixels nearer than the far limit.
    pub exact: usize,
    pub pixels: usize,
}

/// Exact pixels are this many columns and rows apart, before refinement.
pub(crate) const SPACING: usize = 4;
/// [`SPACING`] on a half-resolution view: the same distance in the full picture's pixels.
pub(crate) const HALF_SPACING: usize = 2;

/// Shades every ground pixel of rows `first..height`, as [`ground::run`] would row by row but
/// with the interior of smooth regions interpolated, from exact pixels `spacing` apart (a power
/// of two). Inlined, like every pass, so that it is
/// compiled for the AVX2 copy of the passes too.
#[inline(always)]
pub(crate) fn run(g: &Ground, rows: &[Row], first: usize, spacing: usize, b: &mut Buffers, s: &mut Surfaces) {
    let (w, h) = (g.width, g.height);
    let level = |y: usize| h - 1 - y;
    // The coarse rows: the bottom row and every spacing-th row above it, each shaded at every
    // spacing-th column of its runs and at their last columns, then refined column-wise.
    for y in (first..h).rev().step_by(spacing) {
        let row = &rows[y];
        if !row.ground {
            continue;
        }
        let tol = row_tolerance(g, row);
        s.list.clear();
        for (a, end) in spans(b.spans, y) {
            s.list.extend((a..end).step_by(spacing));
            if (end - 1 - a) % spacing != 0 {
                s.list.push(end - 1);
            }
        }
        shade(g, row, y, b, s);
        let mut step = spacing / 2;
        while step > 0 {
            s.list.clear();
            for (a, end) in spans(b.spans, y) {
                for x in (a + step..end).step_by(2 * step) {
                    let (l, r) = (y * w + x - step, y * w + x + step);
                    if x + step < end && agree(s, l, r, tol) {
                        s.value[y * w + x] = 0.5 * (s.value[l] + s.value[r]);
                        s.gloss[y * w + x] = 0.5 * (s.gloss[l] + s.gloss[r]);
                    } else if x != end - 1 {
                        s.list.push(x);
                    }
                }
            }
            shade(g, row, y, b, s);
            step /= 2;
        }
    }
    // The rows between, halving the distance each time, from the rows `step` above and below
    // (already complete; the bottom row is never one of these).
    let mut step = spacing / 2;
    while step > 0 {
        for y in (first..h).rev().filter(|&y| level(y) % (2 * step) == step) {
            let row = &rows[y];
            if !row.ground {
                continue;
            }
            let tol = row_tolerance(g, row);
            s.list.clear();
            let above_is_ground = y >= first + step && rows[y - step].ground;
            for (a, end) in spans(b.spans, y) {
                if !above_is_ground {
                    s.list.extend(a..end);
                    continue;
                }
                // The means first, over the whole run (packed); where the two neighbours
                // disagree, or the one above is not ground, the exact shading overwrites them.
                mean_of_rows(s.value, w, y, step, a..end);
                mean_of_rows(s.gloss, w, y, step, a..end);
                disagreeing(s, b.ground_from, w, y, step, tol, a..end);
            }
            shade(g, row, y, b, s);
        }
        step /= 2;
    }
    for (y, row) in rows.iter().enumerate().take(h).skip(first) {
        for (a, end) in spans(b.spans, y) {
            if !row.ground {
                ground::beyond(g, y, a..end, b);
                continue;
            }
            s.pixels += end - a;
            ground::finish_span(g, row, y, a..end, s.value, s.gloss, b);
        }
    }
}

/// Row `y` of the row-major `buf` in columns `xs`: the mean of rows `y - step` and `y + step`.
#[inline(always)]
fn mean_of_rows(buf: &mut [f32], w: usize, y: usize, step: usize, xs: std::ops::Range<usize>) {
    let (above, rest) = buf.split_at_mut(y * w);
    let (row, below) = rest.split_at_mut(w);
    let up = &above[(y - step) * w + xs.start..(y - step) * w + xs.end];
    let down = &below[(step - 1) * w + xs.start..(step - 1) * w + xs.end];
    for ((out, &u), &d) in row[xs].iter_mut().zip(up).zip(down) {
        *out = 0.5 * (u + d);
    }
}

/// Appends to `s.list` the columns `xs` of row `y` that cannot be the mean of the rows `step`
/// above and below: the pixel above is not ground, or the two disagree ([`agree`]). Over slices
/// and without branches, since most pixels agree.
#[inline(always)]
fn disagreeing(s: &mut Surfaces, ground_from: &[u32], w: usize, y: usize, step: usize, tol: f32, xs: std::ops::Range<usize>) {
    let n = xs.len();
    let (up, down) = ((y - step) * w + xs.start, (y + step) * w + xs.start);
    let (uv, dv) = (&s.value[up..up + n], &s.value[down..down + n]);
    let (ug, dg) = (&s.gloss[up..up + n], &s.gloss[down..down + n]);
    let from = s.list.len();
    s.list.resize(from + n, 0);
    let out = &mut s.list[from..];
    let mut len = 0;
    for (i, ((((&gf, &u), &d), &gu), &gd)) in ground_from[xs.clone()].iter().zip(uv).zip(dv).zip(ug).zip(dg).enumerate() {
        let keep = (y >= gf as usize + step) & ((u - d).abs() <= tol) & ((gu - gd).abs() <= tol);
        out[len] = xs.start + i;
        len += usize::from(!keep);
    }
    s.list.truncate(from + len);
}

/// Whether the pixels at `i` and `j` agree within `tol` for a pixel between them to be their
/// mean.
#[inline(always)]
fn agree(s: &Surfaces, i: usize, j: usize, tol: f32) -> bool {
    (s.value[i] - s.value[j]).abs() <= tol && (s.gloss[i] - s.gloss[j]).abs() <= tol
}

/// [`TOLERANCE`] before light and fog in row `row`: divided by the light's level and by the
/// most of a difference the fog leaves at the row's depth (straight ahead, where the ray is
/// shortest), at most 1 (a row the fog hides is interpolated wherever it can be).
fn row_tolerance(g: &Ground, row: &Row) -> f32 {
    let keep = (-row.t / g.fog_distance).exp();
    TOLERANCE / (g.level * keep).max(TOLERANCE)
}

/// Shades the columns of `s.list` in row `y` exactly, into the surfaces.
#[inline(always)]
fn shade(g: &Ground, row: &Row, y: usize, b: &Buffers, s: &mut Surfaces) {
    let w = g.width;
    s.exact += s.list.len();
    for chunk in s.list.chunks(L) {
        let lanes = chunk.len();
        let cols: [usize; L] = std::array::from_fn(|i| chunk[i.min(lanes - 1)]);
        let (value, gloss) = ground::surfaces(g, row, &cols, b.dx, b.dy);
        for i in 0..lanes {
            s.value[y * w + cols[i]] = value[i];
            s.gloss[y * w + cols[i]] = gloss[i];
        }
    }
}
