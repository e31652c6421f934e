//! Top-down picture of the map graph: roads, node arrows with labels, action-coloured edges.
//!
//! Map coordinates keep their orientation on the picture (x right, y down), scaled so the
//! longer side is about 1000 pixels. An edge leaves its node along the node's heading and
//! reaches the target along the target's heading; when those two lines cross ahead of the
//! source and behind the target (a turn at a junction) the curve bends through that crossing,
//! so it follows the roads instead of cutting across a block.

use image::{Rgb, RgbImage};

use super::font::{draw_text, text_width, LINE_HEIGHT};
use super::raster;
use super::roads::bounds;
use crate::map::geometry::{RoadGeometry, Vec2};

/// One node on the overview picture.
#[derive(Clone, Debug, PartialEq)]
pub struct OverviewNode {
    pub label: String,
    pub position: Vec2,
    /// Radians, `atan2(dy, dx)`.
    pub heading: f32,
}

/// A directed edge between node indices, drawn with a colour per action (0 left, 1 straight, 2 right).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverviewEdge {
    pub from: usize,
    pub to: usize,
    pub action: u8,
}

/// Colour an edge of `action` is drawn in (grey for unknown actions).
pub fn action_color(action: u8) -> Rgb<u8> {
    match action {
        0 => Rgb([35, 95, 225]),
        1 => Rgb([25, 150, 60]),
        2 => Rgb([220, 50, 40]),
        _ => Rgb([130, 130, 130]),
    }
}

const LONG_SIDE: f32 = 1000.0;
const PAD: f32 = 48.0;
const LEGEND_HEIGHT: f32 = 40.0;
/// Wide enough for the legend.
const MIN_WIDTH: f32 = 620.0;
/// Smallest map extent shown, metres, so a single node is not blown up absurdly.
const MIN_EXTENT_M: f32 = 20.0;
const LABEL_SCALE: u32 = 2;
const BACKGROUND: Rgb<u8> = Rgb([252, 252, 250]);
const INK: Rgb<u8> = Rgb([25, 25, 30]);
const WHITE: Rgb<u8> = Rgb([255, 255, 255]);

/// Top-down picture: roads (when geometry is given), an arrow per node at its pose with its label
/// in readable digits/letters, and edges as thin coloured curves/lines from node to target node.
/// Picture about 1000 px on the long side, white/light background, a legend for the 3 action colours.
pub fn render_overview(geom: Option<&RoadGeometry>, nodes: &[OverviewNode], edges: &[OverviewEdge]) -> RgbImage {
    let frame = Frame::new(geom, nodes);
    let mut img = RgbImage::from_pixel(frame.width, frame.height, BACKGROUND);
    if let Some(g) = geom {
        draw_roads(&mut img, &frame, g);
    }
    for e in edges {
        if let (Some(a), Some(b)) = (nodes.get(e.from), nodes.get(e.to)) {
            draw_edge(&mut img, &frame, a, b, action_color(e.action));
        }
    }
    for n in nodes {
        draw_arrow(&mut img, frame.to_px(n.position), Vec2::from_heading(n.heading));
    }
    for n in nodes {
        draw_label(&mut img, frame.to_px(n.position), Vec2::from_heading(n.heading), &n.label);
    }
    draw_legend(&mut img, nodes.len(), edges.len());
    img
}

/// Where [`render_overview`] draws each node for the same arguments: its pixel position and its
/// heading as a unit vector on the picture, so that routes can be drawn on top of it.
pub fn node_pixels(geom: Option<&RoadGeometry>, nodes: &[OverviewNode]) -> Vec<(Vec2, Vec2)> {
    let frame = Frame::new(geom, nodes);
    nodes.iter().map(|n| (frame.to_px(n.position), Vec2::from_heading(n.heading))).collect()
}

/// The map-to-picture transform and the picture size.
struct Frame {
    origin: Vec2,
    offset: Vec2,
    scale: f32,
    width: u32,
    height: u32,
}

impl Frame {
    fn new(geom: Option<&RoadGeometry>, nodes: &[OverviewNode]) -> Frame {
        let finite = |p: &Vec2| p.x.is_finite() && p.y.is_finite();
        let reach = geom.map_or(0.0, |g| (g.lane_width + g.sidewalk_width).max(0.0)).min(1e3);
        let road_points = geom
            .into_iter()
            .flat_map(|g| &g.segments)
            .flat_map(|s| [s.a, s.b])
            .filter(finite)
            .flat_map(|p| [Vec2::new(p.x - reach, p.y - reach), Vec2::new(p.x + reach, p.y + reach)]);
        let node_points = nodes.iter().map(|n| n.position).filter(finite);
        let (lo, hi) = bounds(road_points.chain(node_points)).unwrap_or((Vec2::new(0.0, 0.0), Vec2::new(100.0, 100.0)));
        let (cx, cy) = (0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
        let (ex, ey) = ((hi.x - lo.x).max(MIN_EXTENT_M), (hi.y - lo.y).max(MIN_EXTENT_M));
        let scale = (LONG_SIDE - 2.0 * PAD) / ex.max(ey);
        let width = (ex * scale + 2.0 * PAD).max(MIN_WIDTH);
        let height = ey * scale + 2.0 * PAD + LEGEND_HEIGHT;
        Frame {
            origin: Vec2::new(cx, cy),
            offset: Vec2::new(0.5 * width, LEGEND_HEIGHT + 0.5 * (height - LEGEND_HEIGHT)),
            scale,
            width: width.round() as u32,
            height: height.round() as u32,
        }
    }

    fn to_px(&self, p: Vec2) -> Vec2 {
        p.sub(self.origin).scale(self.scale).add(self.offset)
    }
}

fn draw_roads(img: &mut RgbImage, frame: &Frame, g: &RoadGeometry) {
    let lw = g.lane_width.max(0.0) * frame.scale;
    let sw = g.sidewalk_width.max(0.0) * frame.scale;
    let layers = [(2.0 * (lw + sw), Rgb([226, 226, 222])), (2.0 * lw, Rgb([186, 186, 192])), (1.0, WHITE)];
    for (width, color) in layers {
        for s in &g.segments {
            raster::line(img, frame.to_px(s.a), frame.to_px(s.b), width, color);
        }
    }
}

/// Pixels an edge keeps away from its source and target arrows.
const EDGE_TRIM_START: f32 = 9.0;
const EDGE_TRIM_END: f32 = 12.0;

fn draw_edge(img: &mut RgbImage, frame: &Frame, from: &OverviewNode, to: &OverviewNode, color: Rgb<u8>) {
    let (p0, p3) = (frame.to_px(from.position), frame.to_px(to.position));
    let (f0, f3) = (Vec2::from_heading(from.heading), Vec2::from_heading(to.heading));
    let curve = edge_curve(p0, f0, p3, f3);
    let start = curve.iter().position(|p| p.sub(p0).length() > EDGE_TRIM_START).unwrap_or(curve.len());
    let end = curve.iter().rposition(|p| p.sub(p3).length() > EDGE_TRIM_END).map_or(0, |i| i + 1);
    let Some(kept) = curve.get(start..end).filter(|k| k.len() >= 2) else {
        return;
    };
    raster::polyline(img, kept, 1.8, color);
    let tip = kept[kept.len() - 1];
    let dir = tip.sub(kept[kept.len() - 2]).normalized();
    let side = Vec2::new(-dir.y, dir.x).scale(3.5);
    let base = tip.sub(dir.scale(8.0));
    raster::triangle(img, [tip.add(dir.scale(1.5)), base.add(side), base.sub(side)], color);
}

/// Points along an edge from `p0` (heading `f0`) to `p3` (heading `f3`), in pixels: the curve
/// [`render_overview`] draws, public so that routes drawn on the picture follow the same roads.
pub fn edge_curve(p0: Vec2, f0: Vec2, p3: Vec2, f3: Vec2) -> Vec<Vec2> {
    const STEPS: usize = 48;
    let rel = p3.sub(p0);
    let denom = f0.cross(f3);
    let corner = (denom.abs() > 0.2)
        .then(|| (rel.cross(f3) / denom, rel.cross(f0) / denom))
        .filter(|&(t, u)| t > 0.0 && u < 0.0)
        .map(|(t, _)| p0.add(f0.scale(t)));
    let handle = 0.4 * rel.length();
    let (c1, c2) = match corner {
        // A quadratic Bezier through the corner, written as the equivalent cubic.
        Some(c) => (p0.add(c.sub(p0).scale(2.0 / 3.0)), p3.add(c.sub(p3).scale(2.0 / 3.0))),
        None => (p0.add(f0.scale(handle)), p3.sub(f3.scale(handle))),
    };
    (0..=STEPS)
        .map(|i| {
            let t = i as f32 / STEPS as f32;
            let s = 1.0 - t;
            p0.scale(s * s * s).add(c1.scale(3.0 * s * s * t)).add(c2.scale(3.0 * s * t * t)).add(p3.scale(t * t * t))
        })
        .collect()
}

fn draw_arrow(img: &mut RgbImage, at: Vec2, f: Vec2) {
    let r = Vec2::new(-f.y, f.x);
    let shape = |grow: f32| {
        let back = at.sub(f.scale(6.0 + grow));
        [at.add(f.scale(9.0 + 1.6 * grow)), back.add(r.scale(5.5 + grow)), back.sub(r.scale(5.5 + grow))]
    };
    raster::triangle(img, shape(1.5), WHITE);
    raster::triangle(img, shape(0.0), INK);
}

/// Puts the label on the node's right, which for a right-hand lane is off the road.
fn draw_label(img: &mut RgbImage, at: Vec2, f: Vec2, label: &str) {
    if label.is_empty() || !(at.x.is_finite() && at.y.is_finite()) {
        return;
    }
    let r = Vec2::new(-f.y, f.x);
    let w = text_width(label, LABEL_SCALE) as f32;
    let h = (label.lines().count().max(1) as u32 * LINE_HEIGHT * LABEL_SCALE) as f32;
    let centre = at.add(r.scale(10.0 + 0.5 * w.max(h))).sub(f.scale(2.0));
    let (x, y) = ((centre.x - 0.5 * w).round() as i64, (centre.y - 0.5 * h).round() as i64);
    raster::rect(img, x - 3, y - 3, x + w as i64 + 3, y + h as i64 + 1, WHITE, 0.85);
    draw_text(img, x as i32, y as i32, label, LABEL_SCALE, INK);
}

fn draw_legend(img: &mut RgbImage, nodes: usize, edges: usize) {
    let y = (0.5 * LEGEND_HEIGHT) as i64;
    let mut x = 16i64;
    for (action, name) in [(0, "LEFT"), (1, "STRAIGHT"), (2, "RIGHT")] {
        let color = action_color(action);
        raster::line(img, Vec2::new(x as f32, y as f32), Vec2::new(x as f32 + 28.0, y as f32), 3.0, color);
        draw_text(img, x as i32 + 36, y as i32 - 7, name, 2, INK);
        x += 36 + text_width(name, 2) as i64 + 28;
    }
    let summary = format!("{nodes} NODES  {edges} EDGES");
    let sx = img.width() as i64 - text_width(&summary, 2) as i64 - 16;
    draw_text(img, sx.max(x) as i32, y as i32 - 7, &summary, 2, INK);
    raster::rect(img, 0, LEGEND_HEIGHT as i64 - 1, img.width() as i64, LEGEND_HEIGHT as i64, Rgb([200, 200, 200]), 1.0);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::geometry::RoadSegment;

    #[test]
    fn draws_roads_nodes_edges_and_survives_bad_input() {
        let geom = RoadGeometry {
            segments: vec![RoadSegment { a: Vec2::new(0.0, 0.0), b: Vec2::new(100.0, 0.0) }],
            lane_width: 3.5,
            sidewalk_width: 2.5,
        };
        let nodes = vec![
            OverviewNode { label: "0".into(), position: Vec2::new(10.0, 1.75), heading: 0.0 },
            OverviewNode { label: "1".into(), position: Vec2::new(90.0, -1.75), heading: std::f32::consts::PI },
            OverviewNode { label: "nan".into(), position: Vec2::new(f32::NAN, 0.0), heading: f32::NAN },
        ];
        let edges = [
            OverviewEdge { from: 0, to: 1, action: 1 },
            OverviewEdge { from: 1, to: 2, action: 0 },
            OverviewEdge { from: 5, to: 0, action: 2 },
        ];
        let img = render_overview(Some(&geom), &nodes, &edges);
        assert!(img.width().max(img.height()).abs_diff(1000) < 60, "{}x{}", img.width(), img.height());
        let green = action_color(1);
        assert!(img.pixels().any(|p| *p == green), "the straight edge is drawn");
        assert!(img.pixels().any(|p| *p == INK), "arrows and labels are drawn");

        let empty = render_overview(None, &[], &[]);
        assert!(empty.width() > 0 && empty.height() > 0);
    }

    #[test]
    fn turns_bend_through_the_junction() {
        // Heading east, then south after a right turn at (100, 0).
        let curve = edge_curve(Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(100.0, 100.0), Vec2::new(0.0, 1.0));
        let mid = curve[curve.len() / 2];
        assert!(mid.x > 60.0 && mid.y < 40.0, "{mid:?}");
    }
}
