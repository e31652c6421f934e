//! One column's strip of a building wall, shaded [`L`] rows at a time.
//!
//! `Strip::shade` in `shading.rs` is a function of the height `z` alone once the column is
//! fixed; here its per-strip constants are taken out of the row loop and the rows are shaded
//! lane-wise. Two exact shortcuts: where the strip lies between window columns (coverage 0) a
//! window adds `(pane - c) * 0`, which leaves `c` as it is, so the panes' hashes are skipped;
//! likewise the door term away from the door.

use super::super::light::Fog;
use super::super::shading::{Strip, LIT_PANE, LIT_SALT};
use super::lanes::{floor, hash, seed_term, to_i32, Filter, F, L};

/// The strip's constants, worked out once per column and wall.
struct Consts {
    fv: Filter,
    fh: f32,
    inv_fh: f32,
    win_h: f32,
    upper_at: f32,
    upper_mid: f32,
    upper_hw: f32,
    columns: f32,
    bay: i32,
    pane_seed: u32,
    lit_seed: u32,
    glass: f32,
    variation: f32,
    lit_windows: f32,
    lit_pane: f32,
    door: f32,
    facade: f32,
    roof_at: f32,
    light: f32,
}

/// Shades rows `rows` of a wall seen at forward depth `depth` into `out[0..rows.len()]`
/// (brightness after fog), as `Strip::shade` and `Fog::apply` would, row by row.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn shade_rows(
    strip: &Strip,
    fog: &Fog,
    depth: f32,
    camera_height: f32,
    horizon: f32,
    focal: f32,
    rows: std::ops::Range<usize>,
    out: &mut [f32],
) {
    let b = strip.building;
    let fh = b.floor_height;
    let win_h = fh * b.window_v;
    let k = Consts {
        fv: Filter { width: strip.fv.width, inv: strip.fv.inv },
        fh,
        inv_fh: 1.0 / fh,
        win_h,
        upper_at: 0.55 * (fh - win_h),
        upper_mid: 0.5 * (fh + strip.floors * fh),
        upper_hw: 0.5 * (strip.floors - 1.0) * fh,
        columns: strip.columns,
        bay: strip.bay,
        pane_seed: seed_term(b.id),
        lit_seed: seed_term(b.id ^ LIT_SALT),
        glass: b.glass,
        variation: strip.variation,
        lit_windows: strip.lit_windows,
        lit_pane: LIT_PANE / strip.light,
        door: strip.door,
        facade: b.facade,
        roof_at: b.height - 0.3,
        light: strip.light,
    };
    let (windows, lit, door) = (k.columns != 0.0, k.lit_windows > 0.0, k.door != 0.0);
    let n = rows.len();
    let mut y0 = rows.start;
    let mut done = 0;
    while done < n {
        let mut z = [0.0f32; L];
        for (i, z) in z.iter_mut().enumerate() {
            // `Lens::z_at` of the row centre.
            let yc = (y0 + i) as f32 + 0.5;
            *z = camera_height - (yc - horizon) * depth / focal;
        }
        let c = match (windows, lit, door) {
            (false, _, false) => shade::<false, false, false>(&k, &z),
            (false, _, true) => shade::<false, false, true>(&k, &z),
            (true, false, false) => shade::<true, false, false>(&k, &z),
            (true, false, true) => shade::<true, false, true>(&k, &z),
            (true, true, false) => shade::<true, true, false>(&k, &z),
            (true, true, true) => shade::<true, true, true>(&k, &z),
        };
        let m = (n - done).min(L);
        // All lanes (packed), then the rows that are the strip's.
        let fogged: F = std::array::from_fn(|i| fog.colour + (c[i] - fog.colour) * fog.keep);
        out[done..done + m].copy_from_slice(&fogged[..m]);
        done += m;
        y0 += m;
    }
}

/// `Strip::shade` of [`L`] heights (before the light's fog), specialised on whether windows,
/// lit windows and the door can show.
#[inline(always)]
fn shade<const WINDOWS: bool, const LIT: bool, const DOOR: bool>(k: &Consts, z: &F) -> F {
    let fv = k.fv;
    let mut c = [0.0f32; L];
    for i in 0..L {
        let z = z[i];
        c[i] = k.facade + 0.12 * fv.cover(z - k.roof_at, 0.3) - 0.1 * fv.cover(z - 0.25, 0.25);
    }
    if WINDOWS {
        let mut window = [0.0f32; L];
        let mut storey = [0i32; L];
        for i in 0..L {
            let z = z[i];
            let upper = fv.periodic(z - k.upper_at, k.fh, k.inv_fh, k.win_h) * fv.cover(z - k.upper_mid, k.upper_hw);
            window[i] = k.columns * (upper + fv.cover(z - 1.7, 0.75));
            storey[i] = to_i32(floor(z / k.fh));
        }
        let mut pane = [0.0f32; L];
        for i in 0..L {
            pane[i] = k.glass + 0.2 * (hash(k.bay, storey[i], k.pane_seed) - 0.5) * k.variation;
        }
        if LIT {
            for i in 0..L {
                let lit = if hash(k.bay, storey[i], k.lit_seed) < k.lit_windows { 1.0 } else { 0.0 };
                let share = lit * k.variation + k.lit_windows * (1.0 - k.variation);
                pane[i] += (k.lit_pane - pane[i]) * share;
            }
        }
        for i in 0..L {
            c[i] += (pane[i] - c[i]) * window[i];
        }
    }
    if DOOR {
        for i in 0..L {
            let door = k.door * fv.cover(z[i] - 1.1, 1.1);
            c[i] += (0.15 - c[i]) * door;
        }
    }
    for v in c.iter_mut() {
        *v *= k.light;
    }
    c
}
