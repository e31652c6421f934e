//! The passes over a view: columns (rays, walls, where sky and ground begin, shadows), rows
//! (sky and ground) and columns again (parked cars and trees).
//!
//! The reference draws a column completely before the next; the order here differs only
//! between things that do not read each other: a ground pixel reads its column's walls and sky
//! (the wet mirror), which are done before it, and cars and trees read the finished ground,
//! walls and sky of their column, as in the reference.

use super::super::shading::GLOW_POWER;
use super::super::view::{enter, Hit, View, FAR_GROUND_M};
use super::ground::{self, Buffers, Ground};
use super::tables::Row;
use super::{cull, shadows, sky, sparse, trees, walls, Clock, Scratch};
use crate::map::geometry::Vec2;

/// First pass: each column's ray, its walls (into `value`/`depth`), the end of its sky, the
/// start of its ground and the ground's shadow factors. Returns whether any column has shadows.
#[inline(always)]
pub(crate) fn walls_and_spans(view: &View, s: &mut Scratch) -> bool {
    let lens = view.lens;
    let light = view.light;
    let w = lens.width as usize;
    s.lists.build(
        view.buildings.iter().map(|b| cull::columns(b, view.pos, view.fwd, view.right, lens.focal, lens.centre_x, lens.width)),
        w,
    );
    s.casters.build(view);
    shadows::clear(view, &mut s.shadow);
    let mut hits: Vec<Hit> = Vec::new();
    let mut any_shaded = false;
    for x in 0..w {
        let d = view.fwd.add(view.right.scale((x as f32 + 0.5 - lens.centre_x) / lens.focal));
        let k = d.length();
        s.dx[x] = d.x;
        s.dy[x] = d.y;
        s.k[x] = k;
        hits.clear();
        hits.extend(s.lists.of(x).iter().filter_map(|&i| enter(view.buildings[i as usize], view.pos, d)));
        hits.sort_unstable_by(|a, b| a.depth.total_cmp(&b.depth));

        let mut open_above = f32::INFINITY;
        let mut ground_from = lens.horizon;
        for (i, hit) in hits.iter().enumerate() {
            let top = lens.row_of(hit.wall.building.height, hit.depth);
            let bottom = lens.row_of(0.0, hit.depth);
            if i == 0 {
                ground_from = bottom;
                open_above = bottom;
            }
            if top < open_above {
                wall(view, hit, d, k, lens.rows(top, open_above.min(bottom)), x, s);
                open_above = top;
            }
            if open_above <= 0.0 {
                break;
            }
        }
        s.sky_end[x] = lens.rows(f32::NEG_INFINITY, open_above.min(lens.horizon)).end as u32;
        let toward_sun = d.scale(1.0 / k).dot(light.sun);
        let look = &light.sky;
        s.glow[x] =
            if look.glow > 0.0 && toward_sun > 0.0 { look.glow * toward_sun.powi(GLOW_POWER) } else { 0.0 };
        let ground_to = hits.first().map_or(FAR_GROUND_M, |h| h.depth);
        let shaded = shadows::spans(view, &s.casters, x, d, ground_to, &mut s.sun, &mut s.contact);
        let ground_rows = lens.rows(ground_from.max(lens.horizon), f32::INFINITY);
        s.ground_from[x] = ground_rows.start as u32;
        s.shaded[x] = shaded;
        if shaded {
            any_shaded = true;
            shadows::factors(view.shadows.sun_depth, &mut s.sun, &mut s.contact, ground_rows, x, w, &mut s.shadow);
        }
    }
    any_shaded
}

/// `View::wall_rows`: one wall's rows of column `x`.
#[inline(always)]
fn wall(view: &View, hit: &Hit, d: Vec2, k: f32, rows: std::ops::Range<usize>, x: usize, s: &mut Scratch) {
    if rows.is_empty() {
        return;
    }
    let lens = view.lens;
    let w = lens.width as usize;
    let n = hit.wall.normal;
    // How far the wall coordinate moves between neighbouring columns (from differentiating
    // the ray/wall intersection), so window textures can be filtered over one pixel.
    let du = (hit.depth
        * (hit.tangent.dot(view.right) - hit.tangent.dot(d) * n.dot(view.right) / n.dot(d).min(-1e-6)))
    .abs()
        / lens.focal;
    let strip = hit.wall.strip(hit.u, du, hit.depth / lens.focal, view.light);
    let fog = view.light.fog(hit.depth * k);
    let out = &mut s.col_value[..rows.len()];
    walls::shade_rows(&strip, &fog, hit.depth, lens.camera_height, lens.horizon, lens.focal, rows.clone(), out);
    // Down the column: every `w`-th value from row `rows.start` (iterators, no bounds checks).
    let at = rows.start * w + x;
    for (px, &v) in s.value[at..].iter_mut().step_by(w).zip(out.iter()) {
        *px = v;
    }
    for px in s.depth[at..].iter_mut().step_by(w).take(rows.len()) {
        *px = hit.depth;
    }
}

/// Second pass, row by row: the sky above each column's walls and the ground below them.
#[inline(always)]
pub(crate) fn sky_and_ground<C: Clock>(view: &View, rows: &[Row], shadows: bool, sparse: Option<usize>, s: &mut Scratch, clock: &mut C) {
    let lens = view.lens;
    let light = view.light;
    let (w, h) = (lens.width as usize, lens.height as usize);
    let g = Ground {
        roads: view.roads,
        pos: view.pos,
        right: view.right,
        seed: view.seed,
        wetness: light.wetness,
        level: light.level,
        fog_colour: light.fog_colour,
        fog_distance: light.fog_distance,
        shadows,
        width: w,
        height: h,
        mirror_scale: 2.0 * lens.camera_height * lens.focal,
    };
    let sky_rows = s.sky_end.iter().copied().max().unwrap_or(0) as usize;
    let ground_rows = s.ground_from.iter().copied().min().unwrap_or(h as u32) as usize;
    s.ground_spans.build(&s.ground_from[..w], ground_rows, h);
    for (y, row) in rows.iter().enumerate().take(h) {
        if y < sky_rows {
            let started = clock.now();
            let mut x = 0;
            while x < w {
                if (y as u32) < s.sky_end[x] {
                    let start = x;
                    while x < w && (y as u32) < s.sky_end[x] {
                        x += 1;
                    }
                    sky::run(
                        &light.sky,
                        view.pos,
                        view.seed,
                        row,
                        y,
                        start..x,
                        w,
                        &s.dx,
                        &s.dy,
                        &s.glow,
                        &mut s.value,
                        &mut s.depth,
                    );
                } else {
                    x += 1;
                }
            }
            clock.add(|t| &mut t.sky_ms, started);
        }
        if y >= ground_rows && sparse.is_none() {
            let started = clock.now();
            let (mut b, _) = ground_buffers(s);
            for (start, end) in ground::spans(b.spans, y) {
                ground::run(&g, row, y, start..end, &mut b);
            }
            clock.add(|t| &mut t.ground_ms, started);
        }
    }
    if let Some(spacing) = sparse {
        // After the whole sky: the wet mirror reads the rows above the ground.
        let started = clock.now();
        let (mut b, mut surfaces) = ground_buffers(s);
        sparse::run(&g, rows, ground_rows.min(h), spacing, &mut b, &mut surfaces);
        clock.add(|t| &mut t.ground_ms, started);
        clock.ground_pixels(surfaces.exact, surfaces.pixels);
    }
}

/// The view's buffers the ground pass reads and writes, and the sparse pass's own.
fn ground_buffers(s: &mut Scratch) -> (Buffers<'_>, sparse::Surfaces<'_>) {
    let b = Buffers {
        dx: &s.dx,
        dy: &s.dy,
        k: &s.k,
        ground_from: &s.ground_from,
        spans: &s.ground_spans,
        shaded: &s.shaded,
        shadow: &s.shadow,
        value: &mut s.value,
        depth: &mut s.depth,
    };
    (b, sparse::Surfaces { value: &mut s.surf, gloss: &mut s.gloss, list: &mut s.list, exact: 0, pixels: 0 })
}

/// Last pass: parked cars and trees, by the reference's own code, on the columns where any of
/// them can show (the same early-outs `View::car` and `View::tree` make first).
#[inline(always)]
pub(crate) fn cars_and_trees(view: &View, s: &mut Scratch) {
    if view.cars.is_empty() && view.trees.is_empty() {
        return;
    }
    let lens = view.lens;
    let (w, h) = (lens.width as usize, lens.height as usize);
    // Each column tests only the trees whose crown its line of sight can pass through (the
    // test `View::tree` makes first), in the reference's order.
    s.trees.build(view.trees.iter().map(|t| cull::circle_columns(t.pos, t.radius, view.pos, view.fwd, view.right, lens.focal, lens.centre_x, lens.width)), w);
    for x in 0..w {
        let d = Vec2::new(s.dx[x], s.dy[x]);
        let k = s.k[x];
        // The rows the cars of this column draw (and read the depth of): those of each part's
        // side and top, exactly as `View::car` works them out.
        let (mut car_from, mut car_to) = (h, 0usize);
        for car in &view.cars {
            let rel = car.centre.sub(view.pos);
            let reach = car.half().length();
            if (d.cross(rel) / k).abs() > reach || rel.dot(d) / k < -reach {
                continue;
            }
            for part in car.parts() {
                let Some(hit) = part.cross(view.pos, d) else { continue };
                let mut add = |r: std::ops::Range<usize>| {
                    if !r.is_empty() {
                        car_from = car_from.min(r.start);
                        car_to = car_to.max(r.end);
                    }
                };
                add(lens.rows(lens.row_of(part.z1, hit.t_in), lens.row_of(part.z0, hit.t_in)));
                if part.z1 < lens.camera_height {
                    add(lens.rows(lens.row_of(part.z1, hit.t_out), lens.row_of(part.z1, hit.t_in)));
                }
            }
        }
        // The rows the trees of this column can touch: a tree at forward depth `t` draws
        // (and reads the depth of) rows between its crown's top and its foot only.
        let (mut from, mut to) = (h as f32, 0.0f32);
        let trees_here = s.trees.of(x);
        for tree in trees_here.iter().map(|&i| view.trees[i as usize]) {
            let rel = tree.pos.sub(view.pos);
            let (along, e) = (rel.dot(d) / k, d.cross(rel) / k);
            if !(along < 0.3 || e.abs() >= tree.radius) {
                let t = along / k;
                from = from.min(lens.row_of(tree.crown_z + tree.radius, t));
                to = to.max(lens.row_of(0.0, t));
            }
        }
        let trees = if from < to {
            // With a margin far above rounding.
            ((from - 2.0).floor().max(0.0) as usize).min(h)..((to + 2.0).ceil().max(0.0) as usize).min(h)
        } else {
            0..0
        };
        let rows = match (car_from < car_to, !trees.is_empty()) {
            (false, false) => continue,
            (true, false) => car_from..car_to,
            (false, true) => trees,
            (true, true) => car_from.min(trees.start)..car_to.max(trees.end),
        };
        let at = rows.start * w + x;
        for (c, &v) in s.col_value[rows.clone()].iter_mut().zip(s.value[at..].iter().step_by(w)) {
            *c = v;
        }
        for (c, &v) in s.col_depth[rows.clone()].iter_mut().zip(s.depth[at..].iter().step_by(w)) {
            *c = v;
        }
        let (value, depth) = (&mut s.col_value[..h], &mut s.col_depth[..h]);
        for car in &view.cars {
            view.car(car, d, k, value, depth);
        }
        let sun_side = view.light.tree_sun_side * Vec2::new(-d.y, d.x).scale(1.0 / k).dot(view.light.sun);
        for tree in trees_here.iter().map(|&i| view.trees[i as usize]) {
            trees::draw(view, tree, d, k, sun_side, value, depth);
        }
        for (px, &c) in s.value[at..].iter_mut().step_by(w).zip(&s.col_value[rows.clone()]) {
            *px = c;
        }
        for (px, &c) in s.depth[at..].iter_mut().step_by(w).zip(&s.col_depth[rows]) {
            *px = c;
        }
    }
}
