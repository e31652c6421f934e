//! A tree in one column, its crown shaded [`L`] rows at a time.
//!
//! `View::tree` shades a crown row by row, a value noise per pixel; along a column everything
//! but the height is fixed, so here the rows go lane-wise through the same float operations
//! (`lanes::value_noise` is the reference's noise bit for bit), and each row is then kept or not
//! by the reference's depth test, crown rows before trunk rows, as the reference runs them.

use super::super::noise::detail;
use super::super::scene::Tree;
use super::super::shading::TRUNK;
use super::super::view::{View, TRUNK_RADIUS_M};
use super::lanes::{value_noise, F, L};
use crate::map::geometry::Vec2;

/// `View::tree`: the tree drawn into one column's `value` and `depth`.
#[inline(always)]
pub(crate) fn draw(view: &View, tree: &Tree, d: Vec2, k: f32, sun_side: f32, value: &mut [f32], depth: &mut [f32]) {
    let lens = view.lens;
    let rel = tree.pos.sub(view.pos);
    let along = rel.dot(d) / k;
    let e = d.cross(rel) / k;
    if along < 0.3 || e.abs() >= tree.radius {
        return;
    }
    let t = along / k;
    let half = (tree.radius * tree.radius - e * e).sqrt();
    let footprint = t / lens.focal;
    let crown = lens.rows(lens.row_of(tree.crown_z + half, t), lens.row_of(tree.crown_z - half, t));
    let trunk = if e.abs() < TRUNK_RADIUS_M {
        lens.rows(lens.row_of(tree.crown_z - 0.5 * tree.radius, t), lens.row_of(0.0, t))
    } else {
        0..0
    };
    let fog = view.light.fog(along);
    let level = view.light.level;
    // `shading::crown`'s terms that do not depend on the height (products only: its sums keep
    // their order below).
    let nx = e / tree.radius;
    let (side, sun) = (0.15 * nx.abs(), sun_side * nx);
    let leaves_x = e * 2.5 + tree.id as f32 * 7.3;
    let fine = detail(footprint, 0.4);
    let below = tree.crown_z - half;
    for rows in [crown, trunk] {
        let mut y0 = rows.start;
        while y0 < rows.end {
            let m = (rows.end - y0).min(L);
            let (mut z, mut zy) = ([0.0f32; L], [0.0f32; L]);
            for i in 0..L {
                // `Lens::z_at` of the row centre.
                let yc = (y0 + i) as f32 + 0.5;
                z[i] = lens.camera_height - (yc - lens.horizon) * t / lens.focal;
                zy[i] = z[i] * 2.5;
            }
            let noise = value_noise(&[leaves_x; L], &zy, tree.id);
            let mut c: F = [0.0; L];
            for i in 0..L {
                let nz = (z[i] - tree.crown_z) / tree.radius;
                let light = 0.85 + 0.35 * nz.clamp(-1.0, 1.0) - side + sun;
                let leaves = noise[i] - 0.5;
                let crown = (tree.shade * light + 0.2 * leaves * fine).max(0.0) * level;
                c[i] = if z[i] < below { TRUNK * level } else { crown };
            }
            for i in 0..m {
                let y = y0 + i;
                if depth[y] > t {
                    value[y] = fog.apply(c[i]);
                    depth[y] = t;
                }
            }
            y0 += m;
        }
    }
}
