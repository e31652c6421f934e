//! Shading of a ground-plane point: asphalt, lane markings, curbs, sidewalks and verges.
//!
//! Each region is a box-filtered coverage over the pixel's ground footprint (two vectors: the
//! ground step of one image column and of one image row), so edges stay smooth and distant
//! dashes fade to their average grey instead of flickering. A wet road is darker, grainier and
//! has puddles; how glossy each point is goes back to the caller, which mirrors the scene in it.

use super::noise::{detail, max, smoothstep, value_noise, BoxFilter};
use super::roads::{Roads, Seg};
use crate::map::geometry::Vec2;

/// Half width of painted lines, metres.
pub(crate) const LINE_HW: f32 = 0.075;
/// Edge lines run this far inside the asphalt edge.
pub(crate) const EDGE_INSET: f32 = 0.3;
pub(crate) const DASH_PERIOD: f32 = 6.0;
pub(crate) const DASH_ON: f32 = 3.0;
/// Centre dashes end this far beyond the junction box.
pub(crate) const DASH_GAP: f32 = 1.5;
pub(crate) const STOP_HW: f32 = 0.2;
/// Stop lines sit this far outside the junction box.
pub(crate) const STOP_GAP: f32 = 0.6;
pub(crate) const CURB_W: f32 = 0.25;
pub(crate) const SIDEWALK_TILE: f32 = 2.0;
/// At most this many segments are considered for one point (junctions have 4 or fewer).
pub(crate) const MAX_NEAR: usize = 16;

pub(crate) const ASPHALT: f32 = 0.27;
pub(crate) const PAINT: f32 = 0.84;
pub(crate) const CENTRE_PAINT: f32 = 0.74;
pub(crate) const CURB: f32 = 0.70;
pub(crate) const SIDEWALK: f32 = 0.58;
pub(crate) const VERGE: f32 = 0.42;

/// Share of each material's brightness that soaking it takes away (wet asphalt darkens most).
pub(crate) const WET_ASPHALT: f32 = 0.35;
pub(crate) const WET_SIDEWALK: f32 = 0.22;
pub(crate) const WET_CURB: f32 = 0.18;
pub(crate) const WET_VERGE: f32 = 0.25;
pub(crate) const WET_PAINT: f32 = 0.12;
/// Extra amplitude of the asphalt's coarse and fine grain on a fully wet road.
pub(crate) const WET_GRAIN: (f32, f32) = (0.04, 0.09);
/// Puddles: noise frequency (per metre), the noise levels where they begin and are full, and
/// how much darker their bottoms look.
pub(crate) const PUDDLE_FREQ: f32 = 0.35;
pub(crate) const PUDDLE_LEVELS: (f32, f32) = (0.58, 0.72);
pub(crate) const PUDDLE_DARK: f32 = 0.35;
/// Gloss of wet asphalt outside puddles (puddles are fully glossy).
pub(crate) const WET_SHEEN: f32 = 0.35;
/// Salt of the puddle noise.
pub(crate) const PUDDLE_SALT: u32 = 0x00C0_FFEE;

/// What a ground point looks like.
pub(crate) struct Surface {
    /// Brightness in `[0, 1]`, before light and fog.
    pub value: f32,
    /// How much of the sky and scene it mirrors, 0 (matte) to 1 (still water).
    pub gloss: f32,
}

/// The ground at `g`, for a pixel whose footprint is spanned by `eu`, `ev`, on a road of
/// `wetness` 0 (dry) to 1.
pub(crate) fn shade(roads: &Roads, g: Vec2, eu: Vec2, ev: Vec2, seed: u32, wetness: f32) -> Surface {
    let (eu_len, ev_len) = (eu.length(), ev.length());
    let lw = roads.lane_width;
    let walk_hw = lw + roads.sidewalk_width;
    let footprint = |axis: Vec2| BoxFilter::new(eu.dot(axis).abs() + ev.dot(axis).abs());

    let ids = roads.near(g);
    let ids = &ids[..ids.len().min(MAX_NEAR)];
    let mut local = [(0.0f32, 0.0f32); MAX_NEAR];
    for (slot, &i) in local.iter_mut().zip(ids) {
        *slot = roads.segs[i as usize].local(g);
    }
    let local = &local[..ids.len()];
    // Inside another road's lanes, a segment's own edge line must give way to the junction.
    let in_other_lanes = |i: usize| {
        local.iter().zip(ids).enumerate().any(|(j, (&(along, lat), &id))| {
            j != i
                && lat.abs() < lw - EDGE_INSET - 2.0 * LINE_HW
                && (0.0..=roads.segs[id as usize].len).contains(&along)
        })
    };

    let (mut road, mut walk, mut curb, mut paint) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    let mut seam = 0.0f32;
    for (i, (&(along, lat), &id)) in local.iter().zip(ids).enumerate() {
        let s = &roads.segs[id as usize];
        let mid = 0.5 * s.len;
        // Farther than this, none of the segment's road or sidewalk can reach into the pixel.
        let reach = walk_hw + eu_len + ev_len;
        if lat.abs() > reach || (along - mid).abs() > mid + reach {
            continue;
        }
        let (fl, ft) = (footprint(s.dir), footprint(Vec2::new(-s.dir.y, s.dir.x)));
        let walk_i = ft.cover(lat, walk_hw) * fl.cover(along - mid, mid + walk_hw);
        if walk_i == 0.0 {
            continue;
        }
        if walk_i > walk {
            walk = walk_i;
            seam = fl.periodic(along + 0.05, SIDEWALK_TILE, 0.1);
        }
        curb = max(curb, ft.cover(lat.abs() - lw - 0.5 * CURB_W, 0.5 * CURB_W) * fl.cover(along - mid, mid + walk_hw));
        let road_i = ft.cover(lat, lw) * fl.cover(along - mid, mid + lw);
        if road_i == 0.0 {
            continue;
        }
        road = max(road, road_i);
        paint = max(paint, markings(s, along, lat, lw, fl, ft, || in_other_lanes(i)));
    }

    let size = eu_len.max(ev_len);
    let coarse = value_noise(g.x * 0.15, g.y * 0.15, seed) - 0.5;
    let fine_weight = detail(size, 0.5);
    let fine =
        if fine_weight > 0.0 { (value_noise(g.x * 2.0, g.y * 2.0, seed ^ 0x55) - 0.5) * fine_weight } else { 0.0 };
    if wetness > 0.0 {
        return wet(g, seed, wetness, coarse, fine, Cover { walk, seam, curb, road, paint });
    }
    let verge = VERGE + 0.10 * coarse + 0.08 * fine;
    let sidewalk = SIDEWALK + 0.03 * coarse + 0.03 * fine - 0.12 * seam;
    let asphalt = ASPHALT + 0.05 * coarse + 0.05 * fine;
    let mut c = verge;
    c += (sidewalk - c) * walk;
    c += (CURB - c) * curb * (1.0 - road);
    c += (asphalt - c) * road;
    Surface { value: c + (PAINT - c) * paint * road, gloss: 0.0 }
}

/// Coverage of each kind of ground over one pixel.
struct Cover {
    walk: f32,
    seam: f32,
    curb: f32,
    road: f32,
    paint: f32,
}

/// The same ground after rain: every material darker, the asphalt grainier, with puddles.
fn wet(g: Vec2, seed: u32, wetness: f32, coarse: f32, fine: f32, k: Cover) -> Surface {
    let soak = |colour: f32, loss: f32| colour * (1.0 - loss * wetness);
    let puddle = smoothstep(
        PUDDLE_LEVELS.0,
        PUDDLE_LEVELS.1,
        value_noise(g.x * PUDDLE_FREQ, g.y * PUDDLE_FREQ, seed ^ PUDDLE_SALT),
    );
    let verge = soak(VERGE + 0.10 * coarse + 0.08 * fine, WET_VERGE);
    let sidewalk = soak(SIDEWALK + 0.03 * coarse + 0.03 * fine - 0.12 * k.seam, WET_SIDEWALK);
    let grain = (0.05 + WET_GRAIN.0 * wetness) * coarse + (0.05 + WET_GRAIN.1 * wetness) * fine;
    let asphalt = soak(ASPHALT + grain, WET_ASPHALT) * (1.0 - PUDDLE_DARK * puddle);
    let mut c = verge;
    c += (sidewalk - c) * k.walk;
    c += (soak(CURB, WET_CURB) - c) * k.curb * (1.0 - k.road);
    c += (asphalt - c) * k.road;
    c += (soak(PAINT, WET_PAINT) - c) * k.paint * k.road * (1.0 - puddle);
    Surface { value: c, gloss: k.road * wetness * (WET_SHEEN + (1.0 - WET_SHEEN) * puddle) }
}

/// Paint coverage of one segment's centre dashes, edge lines and stop lines, given the pixel's
/// filters along (`fl`) and across (`ft`) the segment.
fn markings(
    s: &Seg,
    along: f32,
    lat: f32,
    lw: f32,
    fl: BoxFilter,
    ft: BoxFilter,
    in_other_lanes: impl Fn() -> bool,
) -> f32 {
    let cut_a = if s.shared_a { lw + DASH_GAP } else { 0.0 };
    let cut_b = if s.shared_b { lw + DASH_GAP } else { 0.0 };
    let dashed = (s.len - cut_a - cut_b).max(0.0);
    let mut paint = ft.cover(lat, LINE_HW)
        * fl.periodic(along - cut_a, DASH_PERIOD, DASH_ON)
        * fl.cover(along - cut_a - 0.5 * dashed, 0.5 * dashed)
        * (CENTRE_PAINT / PAINT);
    let mid = 0.5 * s.len;
    let edge = ft.cover(lat.abs() - lw + EDGE_INSET, LINE_HW) * fl.cover(along - mid, mid + lw - EDGE_INSET);
    if edge > 0.0 && !in_other_lanes() {
        paint = max(paint, edge);
    }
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
