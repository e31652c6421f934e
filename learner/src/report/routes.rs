//! Routes of evaluated episodes drawn on the map's overview picture: the start, the goal, the
//! path through the nodes, and where the agent left the road or ran out of actions.

use image::{Rgb, RgbImage};
use navrl::env::Outcome;
use navrl::eval::EpisodeRecord;
use navrl::map::{picture, Map, Vec2};
use navrl::render::font::{draw_text, LINE_HEIGHT};
use navrl::render::{edge_curve, raster};

const PATH: Rgb<u8> = Rgb([150, 40, 200]);
const HALO: Rgb<u8> = Rgb([255, 255, 255]);
const START: Rgb<u8> = Rgb([20, 160, 70]);
const GOAL: Rgb<u8> = Rgb([240, 170, 0]);
const OFFROAD: Rgb<u8> = Rgb([215, 30, 30]);
const INK: Rgb<u8> = Rgb([25, 25, 30]);
const CAPTION_HEIGHT: u32 = 36;
const TEXT_SCALE: u32 = 2;

/// Draws routes on one map; the overview is rendered once and copied per route.
pub struct RoutePainter<'a> {
    map: &'a Map,
    base: RgbImage,
    /// Pixel position and picture-space heading of every node.
    nodes: Vec<(Vec2, Vec2)>,
}

impl<'a> RoutePainter<'a> {
    pub fn new(map: &'a Map) -> Self {
        let (base, nodes) = picture::overview_with_nodes(map);
        RoutePainter { map, base, nodes }
    }

    /// The overview with `ep` drawn on it and a caption strip below it.
    pub fn draw(&self, ep: &EpisodeRecord, title: &str) -> RgbImage {
        let (w, h) = self.base.dimensions();
        let mut img = RgbImage::from_pixel(w, h + CAPTION_HEIGHT, HALO);
        image::imageops::replace(&mut img, &self.base, 0, 0);
        let at = |i: usize| self.nodes.get(i).map(|n| n.0);
        let visited: Vec<usize> = std::iter::once(ep.start).chain(ep.path.iter().copied()).filter(|&i| i < self.nodes.len()).collect();
        // Each step along the curve the overview draws for that edge, so the route follows the roads.
        let legs: Vec<Vec<Vec2>> = visited
            .windows(2)
            .map(|w| {
                let ((p0, f0), (p3, f3)) = (self.nodes[w[0]], self.nodes[w[1]]);
                edge_curve(p0, f0, p3, f3)
            })
            .collect();
        for leg in &legs {
            raster::polyline(&mut img, leg, 8.0, HALO);
        }
        for leg in &legs {
            raster::polyline(&mut img, leg, 4.0, PATH);
        }
        for &i in &visited[1.min(visited.len())..] {
            disc(&mut img, self.nodes[i].0, 7.0, PATH);
        }
        let last = ep.path.last().copied().unwrap_or(ep.start);
        if let Some(g) = at(ep.goal) {
            disc(&mut img, g, 22.0, INK);
            disc(&mut img, g, 18.0, GOAL);
            label(&mut img, g, "GOAL");
        }
        if let Some(s) = at(ep.start) {
            disc(&mut img, s, 20.0, INK);
            disc(&mut img, s, 16.0, START);
            label(&mut img, s, "START");
        }
        if let Some(&(p, heading)) = self.nodes.get(last) {
            match ep.outcome {
                Outcome::Offroad => {
                    // The action that left the road is not kept, so the cross sits just ahead of the node.
                    let c = p.add(heading.scale(18.0));
                    let (a, b) = (Vec2::new(9.0, 9.0), Vec2::new(9.0, -9.0));
                    for d in [a, b] {
                        raster::line(&mut img, c.sub(d), c.add(d), 8.0, HALO);
                    }
                    for d in [a, b] {
                        raster::line(&mut img, c.sub(d), c.add(d), 4.5, OFFROAD);
                    }
                    label(&mut img, c, "OFF ROAD");
                }
                Outcome::Moved => label(&mut img, p, "OUT OF ACTIONS"),
                Outcome::Goal => {}
            }
        }
        let caption = format!("{title}: {}", describe(self.map, ep));
        draw_text(&mut img, 12, (h + (CAPTION_HEIGHT - LINE_HEIGHT * TEXT_SCALE) / 2) as i32, &caption, TEXT_SCALE, INK);
        img
    }
}

/// `12 -> 7: GOAL AFTER 4 ACTIONS, RETURN 9.96` (node ids as in the map file).
pub fn describe(map: &Map, ep: &EpisodeRecord) -> String {
    let id = |i: usize| map.nodes.get(i).map_or_else(|| "?".to_string(), |n| n.id.to_string());
    let actions = ep.path.len() + usize::from(ep.outcome == Outcome::Offroad);
    let how = match ep.outcome {
        Outcome::Goal if ep.success => "GOAL",
        Outcome::Goal => "GOAL (TOO LATE)",
        Outcome::Offroad => "OFF ROAD",
        Outcome::Moved => "OUT OF ACTIONS",
    };
    let plural = if actions == 1 { "" } else { "S" };
    format!("{} -> {}: {how} AFTER {actions} ACTION{plural}, RETURN {:.2}", id(ep.start), id(ep.goal), ep.episode_return)
}

/// Up to `k` episodes worth drawing: successes and failures alternately (in episode order) so
/// that both kinds are shown when there are both.
pub fn pick(episodes: &[EpisodeRecord], k: usize) -> Vec<usize> {
    let wins: Vec<usize> = (0..episodes.len()).filter(|&i| episodes[i].success).collect();
    let losses: Vec<usize> = (0..episodes.len()).filter(|&i| !episodes[i].success).collect();
    let mut out = Vec::new();
    let (mut w, mut l) = (wins.iter(), losses.iter());
    while out.len() < k {
        let (a, b) = (w.next(), l.next());
        if a.is_none() && b.is_none() {
            break;
        }
        out.extend(a.into_iter().chain(b).copied());
    }
    out.truncate(k);
    out.sort_unstable();
    out
}

/// PNG bytes of a picture, to be written atomically by the caller.
pub fn encode_png(img: &RgbImage) -> anyhow::Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).map_err(|e| anyhow::anyhow!("encoding a route picture as PNG: {e}"))?;
    Ok(buf.into_inner())
}

fn disc(img: &mut RgbImage, at: Vec2, diameter: f32, color: Rgb<u8>) {
    raster::line(img, at, at, diameter, color);
}

fn label(img: &mut RgbImage, at: Vec2, text: &str) {
    let w = navrl::render::font::text_width(text, TEXT_SCALE) as i64;
    // Right of and above the point, kept inside the picture.
    let x = (at.x as i64 + 14).min(img.width() as i64 - w - 6).max(3);
    let y = (at.y as i64 - 26).max(3);
    raster::rect(img, x - 3, y - 3, x + w + 3, y + (LINE_HEIGHT * TEXT_SCALE) as i64 + 1, HALO, 0.9);
    draw_text(img, x as i32, y as i32, text, TEXT_SCALE, INK);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep(start: usize, goal: usize, path: Vec<usize>, outcome: Outcome, success: bool) -> EpisodeRecord {
        EpisodeRecord { start, goal, path, outcome, episode_return: if success { 9.97 } else { -5.02 }, success }
    }

    #[test]
    fn picks_successes_and_failures_alternately() {
        let eps: Vec<EpisodeRecord> = [true, true, true, false, true, false].iter().map(|&s| ep(0, 1, vec![1], if s { Outcome::Goal } else { Outcome::Offroad }, s)).collect();
        assert_eq!(pick(&eps, 4), vec![0, 1, 3, 5]);
        assert_eq!(pick(&eps, 1), vec![0]);
        assert_eq!(pick(&eps[..3], 4), vec![0, 1, 2]);
        assert_eq!(pick(&[], 4), Vec::<usize>::new());
    }

    #[test]
    fn draws_the_route_and_the_caption() {
        let map = Map::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../world/maps/example/map.toml")).unwrap();
        let painter = RoutePainter::new(&map);
        // From node index 0, one step to its first reachable neighbour, then off the road.
        let next = map.nodes[0].next.iter().find_map(|t| match t {
            navrl::map::Target::Node(j) => Some(*j),
            navrl::map::Target::Offroad => None,
        });
        let path: Vec<usize> = next.into_iter().collect();
        let e = ep(0, map.len() - 1, path, Outcome::Offroad, false);
        let img = painter.draw(&e, "EPISODE 1");
        assert_eq!(img.height(), painter.base.height() + CAPTION_HEIGHT);
        for color in [PATH, START, GOAL, OFFROAD] {
            assert!(img.pixels().any(|p| *p == color), "{color:?} is drawn");
        }
        assert!(describe(&map, &e).contains("OFF ROAD AFTER 2 ACTIONS, RETURN -5.02"), "{}", describe(&map, &e));
    }
}
