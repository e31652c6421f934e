//! Ground pixels, [`L`] neighbouring columns of one row at a time.
//!
//! Along a row of a flat ground plane the forward depth, a column's ground step and the pixel
//! footprint's reach are the same (see `tables.rs`), so only the ground point and the row step
//! vary from lane to lane. The reference looks up the road segments near each pixel's ground
//! point in a coarse grid and folds them in one by one; here the lanes of a group that fall in
//! the same grid cell (nearly always all of them, except in the few rows next to the horizon)
//! share that cell's segment list and fold each segment into all of them at once, lane-wise,
//! with the reference's `continue`s turned into masks. Everything a lane computes goes through
//! the same float operations, in the same order, as `ground::shade` does for that pixel.

use super::super::ground::{
    ASPHALT, CENTRE_PAINT, CURB, CURB_W, DASH_GAP, DASH_ON, DASH_PERIOD, EDGE_INSET, LINE_HW, MAX_NEAR, PAINT,
    PUDDLE_DARK, PUDDLE_FREQ, PUDDLE_LEVELS, PUDDLE_SALT, SIDEWALK, SIDEWALK_TILE, STOP_GAP, STOP_HW, VERGE,
    WET_ASPHALT, WET_CURB, WET_GRAIN, WET_PAINT, WET_SHEEN, WET_SIDEWALK, WET_VERGE,
};
use super::super::roads::{Roads, Seg};
use super::super::view::{FAR_GROUND_M, MIRROR_BLUR_ROWS, MIRROR_TINT};
use super::lanes::{detail, exp_approx, max, smoothstep, to_i32, value_noise, Filter, F, L};
use super::tables::Row;
use crate::map::geometry::Vec2;

/// A lane's grid cell when its ground point lies outside the grid (no segments).
const NO_CELL: u32 = u32::MAX;

/// What every ground pixel of one view shares.
pub(crate) struct Ground<'a> {
    pub roads: &'a Roads,
    pub pos: Vec2,
    pub right: Vec2,
    pub seed: u32,
    pub wetness: f32,
    pub level: f32,
    pub fog_colour: f32,
    pub fog_distance: f32,
    /// Whether any column has shadow factors to apply.
    pub shadows: bool,
    pub width: usize,
    pub height: usize,
    /// `2 * camera_height * focal`, for the mirror.
    pub mirror_scale: f32,
}

/// The per-view buffers the ground reads and writes.
pub(crate) struct Buffers<'b> {
    pub dx: &'b [f32],
    pub dy: &'b [f32],
    pub k: &'b [f32],
    pub ground_from: &'b [u32],
    pub spans: &'b GroundSpans,
    pub shaded: &'b [bool],
    pub shadow: &'b [f32],
    pub value: &'b mut [f32],
    pub depth: &'b mut [f32],
}

/// The coverage of each kind of ground over the lanes, as `ground::shade` accumulates it.
#[derive(Default)]
struct Cover {
    road: F,
    walk: F,
    curb: F,
    paint: F,
    seam: F,
}

/// Shades the ground pixels of row `y` in columns `xs`, with fog, shadows and mirror.
#[inline(always)]
pub(crate) fn run(g: &Ground, row: &Row, y: usize, xs: std::ops::Range<usize>, b: &mut Buffers) {
    if !row.ground {
        beyond(g, y, xs, b);
        return;
    }
    let mut x0 = xs.start;
    while x0 < xs.end {
        let lanes = (xs.end - x0).min(L);
        // Lanes past the run's end repeat its last column; their results are dropped.
        let cols: [usize; L] = std::array::from_fn(|i| x0 + i.min(lanes - 1));
        let (value, gloss) = surfaces(g, row, &cols, b.dx, b.dy);
        finish(g, row, y, &cols, lanes, &value, &gloss, false, b);
        x0 += lanes;
    }
}

/// Every row's runs of columns whose pixel is ground, found once per view: the passes over the
/// ground go through a row's runs several times.
#[derive(Default)]
pub(crate) struct GroundSpans {
    items: Vec<(u32, u32)>,
    /// Row `y`'s runs are `items[starts[y]..starts[y + 1]]`.
    starts: Vec<u32>,
}

impl GroundSpans {
    /// The runs of rows `first..h`, from each column's first ground row (rows above `first`
    /// have none).
    pub fn build(&mut self, ground_from: &[u32], first: usize, h: usize) {
        let w = ground_from.len();
        self.items.clear();
        self.starts.clear();
        self.starts.resize(first.min(h) + 1, 0);
        for y in first..h {
            let mut x = 0;
            loop {
                while x < w && (y as u32) < ground_from[x] {
                    x += 1;
                }
                if x == w {
                    break;
                }
                let a = x;
                while x < w && (y as u32) >= ground_from[x] {
                    x += 1;
                }
                self.items.push((a as u32, x as u32));
            }
            self.starts.push(self.items.len() as u32);
        }
    }
}

/// The runs of columns whose pixel in row `y` is ground, left to right.
#[inline(always)]
pub(crate) fn spans(table: &GroundSpans, y: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
    let runs = match (table.starts.get(y), table.starts.get(y + 1)) {
        (Some(&a), Some(&b)) => &table.items[a as usize..b as usize],
        _ => &[],
    };
    runs.iter().map(|&(a, b)| (a as usize, b as usize))
}

/// Ground pixels of a row that sees no ground nearer than the far limit: fog.
#[inline(always)]
pub(crate) fn beyond(g: &Ground, y: usize, xs: std::ops::Range<usize>, b: &mut Buffers) {
    for x in xs {
        b.value[y * g.width + x] = g.fog_colour;
        b.depth[y * g.width + x] = FAR_GROUND_M;
    }
}

/// The ground's brightness before light, and its gloss, at the pixels of a row in columns
/// `cols` (lanes may repeat a column): road coverage and ground noise, `ground::shade`.
#[inline(always)]
pub(crate) fn surfaces(g: &Ground, row: &Row, cols: &[usize; L], dx: &[f32], dy: &[f32]) -> (F, F) {
    let t = row.t;
    let eu = g.right.scale(row.t_focal);
    let eu_len = eu.length();
    let (mut gx, mut gy, mut evx, mut evy, mut ev_len) = ([0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L]);
    for i in 0..L {
        let x = cols[i];
        let (dx, dy) = (dx[x], dy[x]);
        gx[i] = g.pos.x + dx * t;
        gy[i] = g.pos.y + dy * t;
        evx[i] = dx * row.t_row;
        evy[i] = dy * row.t_row;
        ev_len[i] = (evx[i] * evx[i] + evy[i] * evy[i]).sqrt();
    }
    let cells = cells(g.roads, &gx, &gy);
    let mut cover = Cover::default();
    let mut done = 0u32;
    for i in 0..L {
        if done >> i & 1 != 0 {
            continue;
        }
        let c = cells[i];
        let mut members = [false; L];
        for j in i..L {
            if cells[j] == c {
                members[j] = true;
                done |= 1 << j;
            }
        }
        if c != NO_CELL {
            let grid = &g.roads.grid;
            let ids = &grid.items[grid.starts[c as usize] as usize..grid.starts[c as usize + 1] as usize];
            let ids = &ids[..ids.len().min(MAX_NEAR)];
            segments(g.roads, ids, &members, &gx, &gy, eu, eu_len, &evx, &evy, &ev_len, &mut cover);
        }
    }
    surface(g, &gx, &gy, eu_len, &ev_len, &cover)
}

/// Light, shadows, the wet mirror and fog on the surfaces of the pixels of row `y` in columns
/// `cols[..lanes]`, stored with the row's depth. `fast_fog` takes the fog's exponential from
/// [`exp_approx`] instead of libm (other bytes, now and then).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn finish(
    g: &Ground,
    row: &Row,
    y: usize,
    cols: &[usize; L],
    lanes: usize,
    value: &F,
    gloss: &F,
    fast_fog: bool,
    b: &mut Buffers,
) {
    let w = g.width;
    let t = row.t;
    let (mut v, mut keep) = ([0.0f32; L], [0.0f32; L]);
    for i in 0..L {
        v[i] = value[i] * g.level;
        keep[i] = -(t * b.k[cols[i]]) / g.fog_distance;
    }
    if g.shadows {
        for i in 0..lanes {
            if b.shaded[cols[i]] {
                v[i] *= b.shadow[y * w + cols[i]];
            }
        }
    }
    if g.wetness > 0.0 {
        mirror_lanes(g, row, cols, &mut v, gloss, b);
    }
    if fast_fog {
        for k in keep.iter_mut() {
            *k = exp_approx(*k);
        }
    } else {
        for k in keep.iter_mut().take(lanes) {
            *k = k.exp();
        }
    }
    let fc = g.fog_colour;
    for i in 0..lanes {
        b.value[y * w + cols[i]] = fc + (v[i] - fc) * keep[i];
        b.depth[y * w + cols[i]] = t;
    }
}

/// [`finish`] with [`exp_approx`] on the pixels of row `y` in columns `xs`, whose surfaces are
/// in the row-major `value` and `gloss`: whole groups of [`L`] neighbouring columns read and
/// write their buffers as slices, which the compiler vectorises (the interpolated ground).
#[inline(always)]
pub(crate) fn finish_span(g: &Ground, row: &Row, y: usize, xs: std::ops::Range<usize>, value: &[f32], gloss: &[f32], b: &mut Buffers) {
    let w = g.width;
    let t = row.t;
    let fc = g.fog_colour;
    let mut x0 = xs.start;
    while x0 + L <= xs.end {
        let at = y * w + x0;
        // Fixed-size views of the group's slices: one bounds check each, and loops the
        // compiler turns into packed operations.
        let group = |s: &[f32], from: usize| -> F { s[from..from + L].try_into().expect("L values") };
        let (surf, k) = (group(value, at), group(b.k, x0));
        let (mut v, mut keep) = ([0.0f32; L], [0.0f32; L]);
        for i in 0..L {
            v[i] = surf[i] * g.level;
            keep[i] = exp_approx(-(t * k[i]) / g.fog_distance);
        }
        if g.shadows {
            let shadow = group(b.shadow, at);
            let shaded: &[bool; L] = b.shaded[x0..x0 + L].try_into().expect("L flags");
            for i in 0..L {
                // A factor of 1 leaves an unshaded pixel exactly as it is.
                v[i] *= if shaded[i] { shadow[i] } else { 1.0 };
            }
        }
        if g.wetness > 0.0 {
            let cols: [usize; L] = std::array::from_fn(|i| x0 + i);
            mirror_lanes(g, row, &cols, &mut v, &group(gloss, at), b);
        }
        let out: &mut [f32; L] = (&mut b.value[at..at + L]).try_into().expect("L values");
        for i in 0..L {
            out[i] = fc + (v[i] - fc) * keep[i];
        }
        b.depth[at..at + L].fill(t);
        x0 += L;
    }
    if x0 < xs.end {
        let lanes = xs.end - x0;
        let cols: [usize; L] = std::array::from_fn(|i| x0 + i.min(lanes - 1));
        let v = std::array::from_fn(|i| value[y * w + cols[i]]);
        let gl = std::array::from_fn(|i| gloss[y * w + cols[i]]);
        finish(g, row, y, &cols, lanes, &v, &gl, true, b);
    }
}

/// Each lane's grid cell, as `Grid::at` finds it.
#[inline(always)]
fn cells(roads: &Roads, gx: &F, gy: &F) -> [u32; L] {
    let grid = &roads.grid;
    let (nx, ny) = (grid.nx as f32, grid.ny as f32);
    let mut out = [NO_CELL; L];
    for i in 0..L {
        let fx = (gx[i] - grid.origin.x) / grid.cell;
        let fy = (gy[i] - grid.origin.y) / grid.cell;
        if fx >= 0.0 && fy >= 0.0 && fx < nx && fy < ny {
            // Both ratios lie in `[0, cells)` here, so the `i32` truncation is `as usize`'s.
            let cx = (to_i32(fx) as usize).min(grid.nx - 1);
            let cy = (to_i32(fy) as usize).min(grid.ny - 1);
            out[i] = (cy * grid.nx + cx) as u32;
        }
    }
    out
}

/// Folds the segments `ids` of one grid cell into the coverage of the lanes in `members`, as
/// the segment loop of `ground::shade` does.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn segments(
    roads: &Roads,
    ids: &[u32],
    members: &[bool; L],
    gx: &F,
    gy: &F,
    eu: Vec2,
    eu_len: f32,
    evx: &F,
    evy: &F,
    ev_len: &F,
    cover: &mut Cover,
) {
    let lw = roads.lane_width;
    let walk_hw = lw + roads.sidewalk_width;
    let mut along = [[0.0f32; L]; MAX_NEAR];
    let mut lat = [[0.0f32; L]; MAX_NEAR];
    // Bit j of a lane: its point lies within segment j's lanes (`in_other_lanes`).
    let mut in_lanes = [0u32; L];
    let lanes_limit = lw - EDGE_INSET - 2.0 * LINE_HW;
    for (j, &id) in ids.iter().enumerate() {
        let s = &roads.segs[id as usize];
        for i in 0..L {
            // `Seg::local`.
            let (rx, ry) = (gx[i] - s.a.x, gy[i] - s.a.y);
            let (al, la) = (rx * s.dir.x + ry * s.dir.y, s.dir.x * ry - s.dir.y * rx);
            along[j][i] = al;
            lat[j][i] = la;
            let inside = la.abs() < lanes_limit && (0.0..=s.len).contains(&al);
            in_lanes[i] |= (inside as u32) << j;
        }
    }
    for (j, &id) in ids.iter().enumerate() {
        let s = &roads.segs[id as usize];
        let normal = Vec2::new(-s.dir.y, s.dir.x);
        let mid = 0.5 * s.len;
        let (al, la) = (&along[j], &lat[j]);
        // The reference's three `continue`s, as masks; a stage runs only when some lane of the
        // group is still in, which is what keeps segments far from every lane cheap.
        let mut near = [false; L];
        for i in 0..L {
            // Farther than this, none of the segment's road or sidewalk can reach into the pixel.
            let reach = walk_hw + eu_len + ev_len[i];
            near[i] = members[i] && !(la[i].abs() > reach || (al[i] - mid).abs() > mid + reach);
        }
        if !near.iter().any(|&n| n) {
            continue;
        }
        let (eu_l, eu_t) = (eu.dot(s.dir).abs(), eu.dot(normal).abs());
        let mut fl = [Filter { width: 0.0, inv: 0.0 }; L];
        let mut ft = fl;
        let mut on_walk = [false; L];
        for i in 0..L {
            fl[i] = Filter::new(eu_l + (evx[i] * s.dir.x + evy[i] * s.dir.y).abs());
            ft[i] = Filter::new(eu_t + (evx[i] * normal.x + evy[i] * normal.y).abs());
            let walk_i = ft[i].cover(la[i], walk_hw) * fl[i].cover(al[i] - mid, mid + walk_hw);
            on_walk[i] = near[i] && walk_i != 0.0;
            let wider = on_walk[i] && walk_i > cover.walk[i];
            let seam = fl[i].periodic(al[i] + 0.05, SIDEWALK_TILE, 1.0 / SIDEWALK_TILE, 0.1);
            cover.seam[i] = if wider { seam } else { cover.seam[i] };
            cover.walk[i] = if wider { walk_i } else { cover.walk[i] };
        }
        if !on_walk.iter().any(|&n| n) {
            continue;
        }
        let mut on_road = [false; L];
        for i in 0..L {
            let (fl, ft) = (fl[i], ft[i]);
            let curb = ft.cover(la[i].abs() - lw - 0.5 * CURB_W, 0.5 * CURB_W) * fl.cover(al[i] - mid, mid + walk_hw);
            cover.curb[i] = if on_walk[i] { max(cover.curb[i], curb) } else { cover.curb[i] };
            let road_i = ft.cover(la[i], lw) * fl.cover(al[i] - mid, mid + lw);
            on_road[i] = on_walk[i] && road_i != 0.0;
            cover.road[i] = if on_road[i] { max(cover.road[i], road_i) } else { cover.road[i] };
        }
        if !on_road.iter().any(|&n| n) {
            continue;
        }
        let k = SegConsts::of(s, lw);
        for i in 0..L {
            let in_other_lanes = in_lanes[i] & !(1u32 << j) != 0;
            let paint = markings(s, &k, al[i], la[i], lw, fl[i], ft[i], in_other_lanes);
            cover.paint[i] = if on_road[i] { max(cover.paint[i], paint) } else { cover.paint[i] };
        }
    }
}

/// A segment's marking constants (`ground::markings`).
struct SegConsts {
    cut_a: f32,
    half_dashed: f32,
}

impl SegConsts {
    #[inline(always)]
    fn of(s: &Seg, lw: f32) -> SegConsts {
        let cut_a = if s.shared_a { lw + DASH_GAP } else { 0.0 };
        let cut_b = if s.shared_b { lw + DASH_GAP } else { 0.0 };
        let dashed = (s.len - cut_a - cut_b).max(0.0);
        SegConsts { cut_a, half_dashed: 0.5 * dashed }
    }
}

/// `ground::markings` for one lane, with `in_other_lanes` already known.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn markings(s: &Seg, k: &SegConsts, along: f32, lat: f32, lw: f32, fl: Filter, ft: Filter, in_other_lanes: bool) -> f32 {
    let mut paint = ft.cover(lat, LINE_HW)
        * fl.periodic(along - k.cut_a, DASH_PERIOD, 1.0 / DASH_PERIOD, DASH_ON)
        * fl.cover(along - k.cut_a - k.half_dashed, k.half_dashed)
        * (CENTRE_PAINT / PAINT);
    let mid = 0.5 * s.len;
    let edge = ft.cover(lat.abs() - lw + EDGE_INSET, LINE_HW) * fl.cover(along - mid, mid + lw - EDGE_INSET);
    paint = if edge > 0.0 && !in_other_lanes { max(paint, edge) } else { paint };
    // Stop lines cross only the lane that arrives at a junction (traffic keeps right).
    let lane = |side: f32| ft.cover(lat - side * 0.5 * lw, 0.5 * lw - EDGE_INSET);
    if s.stop_b {
        paint = max(paint, fl.cover(along - (s.len - lw - STOP_GAP), STOP_HW) * lane(1.0));
    }
    if s.stop_a {
        paint = max(paint, fl.cover(along - (lw + STOP_GAP), STOP_HW) * lane(-1.0));
    }
    paint
}

/// The lanes' brightness and gloss from their coverage and the ground noise (the end of
/// `ground::shade`, and `ground::wet` on a wet road).
#[inline(always)]
fn surface(g: &Ground, gx: &F, gy: &F, eu_len: f32, ev_len: &F, k: &Cover) -> (F, F) {
    let seed = g.seed;
    let scaled = |f: f32| {
        let (mut x, mut y) = ([0.0f32; L], [0.0f32; L]);
        for i in 0..L {
            x[i] = gx[i] * f;
            y[i] = gy[i] * f;
        }
        (x, y)
    };
    let (cx, cy) = scaled(0.15);
    let coarse_n = value_noise(&cx, &cy, seed);
    let mut fine_weight = [0.0f32; L];
    let mut any_fine = false;
    for i in 0..L {
        let size = eu_len.max(ev_len[i]);
        fine_weight[i] = detail(size, 0.5);
        any_fine |= fine_weight[i] > 0.0;
    }
    let mut coarse = [0.0f32; L];
    let mut fine = [0.0f32; L];
    for i in 0..L {
        coarse[i] = coarse_n[i] - 0.5;
    }
    if any_fine {
        let (fx, fy) = scaled(2.0);
        let n = value_noise(&fx, &fy, seed ^ 0x55);
        for i in 0..L {
            fine[i] = if fine_weight[i] > 0.0 { (n[i] - 0.5) * fine_weight[i] } else { 0.0 };
        }
    }
    let mut value = [0.0f32; L];
    let mut gloss = [0.0f32; L];
    let wetness = g.wetness;
    if wetness > 0.0 {
        let soak = |colour: f32, loss: f32| colour * (1.0 - loss * wetness);
        let (px, py) = scaled(PUDDLE_FREQ);
        let n = value_noise(&px, &py, seed ^ PUDDLE_SALT);
        for i in 0..L {
            let (coarse, fine) = (coarse[i], fine[i]);
            let puddle = smoothstep(PUDDLE_LEVELS.0, PUDDLE_LEVELS.1, n[i]);
            let verge = soak(VERGE + 0.10 * coarse + 0.08 * fine, WET_VERGE);
            let sidewalk = soak(SIDEWALK + 0.03 * coarse + 0.03 * fine - 0.12 * k.seam[i], WET_SIDEWALK);
            let grain = (0.05 + WET_GRAIN.0 * wetness) * coarse + (0.05 + WET_GRAIN.1 * wetness) * fine;
            let asphalt = soak(ASPHALT + grain, WET_ASPHALT) * (1.0 - PUDDLE_DARK * puddle);
            let mut c = verge;
            c += (sidewalk - c) * k.walk[i];
            c += (soak(CURB, WET_CURB) - c) * k.curb[i] * (1.0 - k.road[i]);
            c += (asphalt - c) * k.road[i];
            c += (soak(PAINT, WET_PAINT) - c) * k.paint[i] * k.road[i] * (1.0 - puddle);
            value[i] = c;
            gloss[i] = k.road[i] * wetness * (WET_SHEEN + (1.0 - WET_SHEEN) * puddle);
        }
    } else {
        for i in 0..L {
            let (coarse, fine) = (coarse[i], fine[i]);
            let verge = VERGE + 0.10 * coarse + 0.08 * fine;
            let sidewalk = SIDEWALK + 0.03 * coarse + 0.03 * fine - 0.12 * k.seam[i];
            let asphalt = ASPHALT + 0.05 * coarse + 0.05 * fine;
            let mut c = verge;
            c += (sidewalk - c) * k.walk[i];
            c += (CURB - c) * k.curb[i] * (1.0 - k.road[i]);
            c += (asphalt - c) * k.road[i];
            value[i] = c + (PAINT - c) * k.paint[i] * k.road[i];
        }
    }
    (value, gloss)
}

/// `View::mirror` for the pixels of row `row` in columns `cols` whose gloss is positive (the
/// others keep `v`), lane-wise: reading the rows above the ground (walls and sky, all drawn by
/// now) from the row-major buffers, with the same operations per lane as the reference.
#[inline(always)]
fn mirror_lanes(g: &Ground, row: &Row, cols: &[usize; L], v: &mut F, gloss: &F, b: &Buffers) {
    let w = g.width;
    let mirrored = row.mirrored;
    let mut last = [0usize; L];
    let mut first = [0usize; L];
    for i in 0..L {
        last[i] = (b.ground_from[cols[i]] as usize).min(g.height).saturating_sub(1);
    }
    // `(row.max(0.0) as usize).min(last)`: below 2^31 the truncation is `to_i32`'s, above it
    // (or saturated) the minimum is `last` either way.
    let at = |r: f32, last: usize| (to_i32(r.max(0.0)) as u32 as usize).min(last);
    let mut seen_depth = [0.0f32; L];
    for i in 0..L {
        seen_depth[i] = b.depth[at(mirrored, last[i]) * w + cols[i]];
    }
    for i in 0..L {
        let seen = if seen_depth[i].is_finite() { mirrored + g.mirror_scale / seen_depth[i] } else { mirrored };
        first[i] = at(seen, last[i]);
    }
    let mut image = [0.0f32; L];
    // Mostly the lanes are neighbouring columns that mirror the same rows (the sky, or one
    // wall): then each blurred row is one contiguous load, summed in the same order.
    let rows0 = (first[0] + MIRROR_BLUR_ROWS).min(last[0] + 1) - first[0];
    let same_rows = (0..L).all(|i| first[i] == first[0] && (first[i] + MIRROR_BLUR_ROWS).min(last[i] + 1) - first[i] == rows0);
    if same_rows && cols[L - 1] == cols[0] + (L - 1) {
        let at = first[0] * w + cols[0];
        let row = |j: usize| -> F { b.value[at + j * w..at + j * w + L].try_into().expect("L values") };
        let mut sum = row(0);
        for j in 1..MIRROR_BLUR_ROWS {
            if j < rows0 {
                let next = row(j);
                for i in 0..L {
                    sum[i] += next[i];
                }
            }
        }
        for i in 0..L {
            image[i] = sum[i] / rows0 as f32 * MIRROR_TINT;
        }
    } else {
        mirror_image(cols, &first, &last, w, b, &mut image);
    }
    for i in 0..L {
        let mirrored_v = v[i] + (image[i] - v[i]) * gloss[i] * row.reflectance;
        v[i] = if gloss[i] > 0.0 { mirrored_v } else { v[i] };
    }
}

/// The blurred mirror image of each lane, one lane at a time.
#[inline(always)]
fn mirror_image(cols: &[usize; L], first: &[usize; L], last: &[usize; L], w: usize, b: &Buffers, image: &mut F) {
    for i in 0..L {
        let rows = (first[i] + MIRROR_BLUR_ROWS).min(last[i] + 1) - first[i];
        // The reference's sum starts from -0.0, to which adding the first value gives it.
        let mut sum = b.value[first[i] * w + cols[i]];
        for j in 1..MIRROR_BLUR_ROWS {
            if j < rows {
                sum += b.value[(first[i] + j) * w + cols[i]];
            }
        }
        image[i] = sum / rows as f32 * MIRROR_TINT;
    }
}
