//! The overview picture of a map: roads where the map has geometry, every node at its pose
//! (or on a circle when the map has no poses) with its id, and an arrow per valid action.

use image::RgbImage;

use super::geometry::{RoadGeometry, Vec2};
use super::{Map, Target};
use crate::render::{node_pixels, render_overview, OverviewEdge, OverviewNode};

pub fn overview(map: &Map) -> RgbImage {
    let (geometry, nodes, edges) = parts(map);
    render_overview(geometry, &nodes, &edges)
}

/// The overview picture and, per node index, where it is drawn: pixel position and heading (a
/// unit vector on the picture). For drawing routes on top of the picture.
pub fn overview_with_nodes(map: &Map) -> (RgbImage, Vec<(Vec2, Vec2)>) {
    let (geometry, nodes, edges) = parts(map);
    (render_overview(geometry, &nodes, &edges), node_pixels(geometry, &nodes))
}

fn parts(map: &Map) -> (Option<&RoadGeometry>, Vec<OverviewNode>, Vec<OverviewEdge>) {
    let n = map.len();
    let radius = 10.0 * n as f32;
    let nodes: Vec<OverviewNode> = map
        .nodes
        .iter()
        .enumerate()
        .map(|(i, node)| {
            let (position, heading) = match node.pose {
                Some(p) => (p.position, p.heading),
                None => {
                    // No pose: spread nodes on a circle, pointing along it, so edges stay readable.
                    let a = std::f32::consts::TAU * i as f32 / n as f32;
                    (Vec2::new(radius * a.cos(), radius * a.sin()), a + std::f32::consts::FRAC_PI_2)
                }
            };
            OverviewNode { label: node.id.to_string(), position, heading }
        })
        .collect();
    let mut edges = Vec::new();
    for (i, node) in map.nodes.iter().enumerate() {
        for (a, t) in node.next.iter().enumerate() {
            if let Target::Node(j) = t {
                edges.push(OverviewEdge { from: i, to: *j, action: a as u8 });
            }
        }
    }
    let geometry = if map.nodes.iter().all(|n| n.pose.is_some()) { map.geometry.as_ref() } else { None };
    (geometry, nodes, edges)
}
