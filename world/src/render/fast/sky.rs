//! Sky pixels, [`L`] neighbouring columns of one row at a time.
//!
//! `shading::sky` splits into what depends on the row alone (the clear gradient, the cloud
//! fade-in, the distance to the cloud layer, the glow's falloff: `tables.rs`), on the column
//! alone (the glow toward the sun, worked out by the column pass) and on the pixel (the two
//! cloud noises). Only the last is computed per pixel, lane-wise.

use super::super::light::SkyLook;
use super::lanes::{smoothstep, value_noise, L};
use super::tables::Row;
use crate::map::geometry::Vec2;

/// Shades the sky pixels of row `y` in columns `xs`: `value` gets the brightness, `depth`
/// infinity. `dx`, `dy` are the columns' ray directions and `glow` their glow factor
/// (`look.glow * toward_sun^8`, 0 where the reference adds no glow).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn run(
    look: &SkyLook,
    pos: Vec2,
    seed: u32,
    row: &Row,
    y: usize,
    xs: std::ops::Range<usize>,
    width: usize,
    dx: &[f32],
    dy: &[f32],
    glow: &[f32],
    value: &mut [f32],
    depth: &mut [f32],
) {
    let base = row.clear + (look.grey - row.clear) * look.overcast;
    let mut x0 = xs.start;
    while x0 < xs.end {
        let lanes = (xs.end - x0).min(L);
        let col = |i: usize| x0 + i.min(lanes - 1);
        let mut v = [base; L];
        if row.fade != 0.0 {
            let (mut ax, mut ay, mut bx, mut by) = ([0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L]);
            for i in 0..L {
                let x = col(i);
                let (px, py) = (pos.x + dx[x] * row.cloud_dist, pos.y + dy[x] * row.cloud_dist);
                ax[i] = px / 260.0;
                ay[i] = py / 260.0;
                bx[i] = px / 80.0;
                by[i] = py / 80.0;
            }
            let (a, b) = (value_noise(&ax, &ay, seed), value_noise(&bx, &by, seed ^ 0x9e37));
            for i in 0..L {
                let n = 0.65 * a[i] + 0.35 * b[i];
                let cloud = smoothstep(look.cloud_levels.0, look.cloud_levels.1, n) * row.fade;
                // Under an overcast the thicker parts of the deck are the darker ones.
                let white = look.cloud_white - look.cloud_lumps * (n - 0.5);
                v[i] = base + (white - base) * look.cover * cloud;
            }
        }
        for i in 0..lanes {
            let x = x0 + i;
            let mut v = v[i];
            // The reference adds the glow only where it is positive; adding `0 * falloff`
            // elsewhere leaves the (positive) brightness exactly as it is.
            v += glow[x] * row.glow_falloff;
            v *= look.level;
            if look.fog_keep < 1.0 {
                v = look.fog_colour + (v - look.fog_colour) * look.fog_keep;
            }
            value[y * width + x] = v;
            depth[y * width + x] = f32::INFINITY;
        }
        x0 += lanes;
    }
}
