//! Anti-aliased 2-D drawing on RGB pictures: thick lines, filled triangles and rectangles.
//!
//! Shapes are rasterised by coverage estimated from each pixel centre's signed distance to the
//! shape, which is enough for smooth roads, curves and arrows at overview scale. Public so that
//! tools can draw on the overview picture (routes of evaluated episodes).

use image::{Rgb, RgbImage};

use crate::map::geometry::Vec2;

/// Mixes `color` into pixel `(x, y)` with weight `alpha`; pixels outside are ignored.
pub fn blend(img: &mut RgbImage, x: i64, y: i64, color: Rgb<u8>, alpha: f32) {
    if alpha <= 0.0 || x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 {
        return;
    }
    let a = alpha.min(1.0);
    let p = img.get_pixel_mut(x as u32, y as u32);
    for (dst, &src) in p.0.iter_mut().zip(&color.0) {
        *dst = (*dst as f32 + (src as f32 - *dst as f32) * a).round() as u8;
    }
}

/// Pixel range covering `[lo, hi]`, clipped to `0..size`.
fn span(lo: f32, hi: f32, size: u32) -> std::ops::Range<i64> {
    let lo = lo.floor().max(0.0) as i64;
    let hi = (hi.ceil() + 1.0).min(size as f32).max(0.0) as i64;
    lo..hi.max(lo)
}

fn all_finite(points: &[Vec2]) -> bool {
    points.iter().all(|p| p.x.is_finite() && p.y.is_finite())
}

/// A line from `a` to `b` with round caps, `width` pixels wide.
pub fn line(img: &mut RgbImage, a: Vec2, b: Vec2, width: f32, color: Rgb<u8>) {
    if !all_finite(&[a, b]) {
        return;
    }
    let r = 0.5 * width.max(0.0);
    let ab = b.sub(a);
    let len2 = ab.dot(ab).max(1e-12);
    for y in span(a.y.min(b.y) - r - 1.0, a.y.max(b.y) + r + 1.0, img.height()) {
        for x in span(a.x.min(b.x) - r - 1.0, a.x.max(b.x) + r + 1.0, img.width()) {
            let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let t = (p.sub(a).dot(ab) / len2).clamp(0.0, 1.0);
            let dist = p.sub(a.add(ab.scale(t))).length();
            blend(img, x, y, color, (r + 0.5 - dist).clamp(0.0, 1.0));
        }
    }
}

/// A polyline through `points`.
pub fn polyline(img: &mut RgbImage, points: &[Vec2], width: f32, color: Rgb<u8>) {
    for pair in points.windows(2) {
        line(img, pair[0], pair[1], width, color);
    }
}

/// A filled triangle (either winding).
pub fn triangle(img: &mut RgbImage, t: [Vec2; 3], color: Rgb<u8>) {
    if !all_finite(&t) {
        return;
    }
    let area = t[1].sub(t[0]).cross(t[2].sub(t[0]));
    if area.abs() < 1e-6 {
        return;
    }
    let sign = area.signum();
    let (lo_x, hi_x) = (t[0].x.min(t[1].x).min(t[2].x), t[0].x.max(t[1].x).max(t[2].x));
    let (lo_y, hi_y) = (t[0].y.min(t[1].y).min(t[2].y), t[0].y.max(t[1].y).max(t[2].y));
    for y in span(lo_y - 1.0, hi_y + 1.0, img.height()) {
        for x in span(lo_x - 1.0, hi_x + 1.0, img.width()) {
            let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            // Signed distance to the nearest edge, positive inside.
            let inside = (0..3)
                .map(|i| {
                    let (a, b) = (t[i], t[(i + 1) % 3]);
                    sign * b.sub(a).cross(p.sub(a)) / b.sub(a).length().max(1e-6)
                })
                .fold(f32::INFINITY, f32::min);
            blend(img, x, y, color, (inside + 0.5).clamp(0.0, 1.0));
        }
    }
}

/// An axis-aligned rectangle `[x0, x1) x [y0, y1)` mixed in with weight `alpha`.
pub fn rect(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, color: Rgb<u8>, alpha: f32) {
    for y in y0.max(0)..y1.min(img.height() as i64) {
        for x in x0.max(0)..x1.min(img.width() as i64) {
            blend(img, x, y, color, alpha);
        }
    }
}
