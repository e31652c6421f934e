//! CARLA planner files (`PythonClient/carla/planner/TownXX.txt`, the 0.8-era planner): five
//! header lines, then one directed road segment per line, `x1,y1 x2,y2 length`, in grid units.
//!
//! Conversion: every directed segment u→v is one node (the lane arriving at junction v); at
//! that node each outgoing segment v→w with w ≠ u (no U-turns) is classified as a left,
//! straight or right turn from the two directions, and the remaining actions leave the road.
//! Grid y grows southwards as in CARLA's top-down view, so a clockwise turn is a right turn.

use std::collections::BTreeMap;
use std::path::Path;

use super::geometry::{CameraPose, RoadGeometry, RoadSegment, Vec2};
use super::{Action, Map, MapError, RawNode, RawTarget, ViewSource, NUM_ACTIONS};

/// Metres per planner grid unit (Town 02 is about 200 m across on a 24-unit grid).
pub const METRES_PER_UNIT: f32 = 8.0;
/// Lane width used for rendering; CARLA towns use about 3.5 m.
pub const LANE_WIDTH_M: f32 = 3.5;
pub const SIDEWALK_WIDTH_M: f32 = 2.5;
/// How far before the junction's edge the camera stands, metres.
pub const CAMERA_BACK_M: f32 = 6.0;
/// |sin| of the turn angle below which a turn counts as straight on.
const STRAIGHT_SIN: f32 = 0.5;
const HEADER_LINES: usize = 5;

pub fn load(path: &Path) -> Result<Map, MapError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| MapError::Io { file: file.clone(), source: e })?;
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    parse(&text, &name, &file)
}

/// Parses planner text; `file` names the source in errors.
pub fn parse(text: &str, name: &str, file: &str) -> Result<Map, MapError> {
    let lines: Vec<&str> = text.lines().collect();
    if lines.len() < HEADER_LINES {
        return Err(MapError::PlannerLine {
            file: file.into(),
            line: lines.len() + 1,
            message: format!("expected {HEADER_LINES} header lines, the file ends after {}", lines.len()),
        });
    }
    let mut directed: Vec<([i64; 2], [i64; 2])> = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(HEADER_LINES) {
        let line_no = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let seg = parse_segment(line).map_err(|message| MapError::PlannerLine {
            file: file.into(),
            line: line_no,
            message: format!("{message} (expected `x1,y1 x2,y2 length`, got `{}`)", line.trim()),
        })?;
        if seg.0 == seg.1 {
            return Err(MapError::PlannerLine {
                file: file.into(),
                line: line_no,
                message: "segment starts and ends at the same point".into(),
            });
        }
        if directed.contains(&seg) {
            return Err(MapError::PlannerLine { file: file.into(), line: line_no, message: "duplicate segment".into() });
        }
        directed.push(seg);
    }

    let to_m = |p: [i64; 2]| Vec2::new(p[0] as f32 * METRES_PER_UNIT, p[1] as f32 * METRES_PER_UNIT);
    let dir = |s: &([i64; 2], [i64; 2])| to_m(s.1).sub(to_m(s.0)).normalized();
    let mut nodes = Vec::with_capacity(directed.len());
    for (i, seg) in directed.iter().enumerate() {
        let d_in = dir(seg);
        let mut next = [RawTarget::Offroad; NUM_ACTIONS];
        for (j, out) in directed.iter().enumerate() {
            if out.0 != seg.1 || out.1 == seg.0 {
                continue;
            }
            let d_out = dir(out);
            let sin = d_in.cross(d_out);
            let action = if sin.abs() < STRAIGHT_SIN {
                if d_in.dot(d_out) <= 0.0 {
                    continue; // a sharp reversal is a U-turn, which the environment does not offer
                }
                Action::Straight
            } else if sin > 0.0 {
                Action::Right
            } else {
                Action::Left
            };
            if let RawTarget::Node(other) = next[action.index()] {
                return Err(MapError::Node {
                    file: file.into(),
                    node: i.to_string(),
                    message: format!(
                        "roads to nodes {other} and {j} both count as `{}`; the planner graph is ambiguous here",
                        action.name()
                    ),
                });
            }
            next[action.index()] = RawTarget::Node(j as u32);
        }
        let right = Vec2::new(-d_in.y, d_in.x);
        let position = to_m(seg.1)
            .sub(d_in.scale(LANE_WIDTH_M + CAMERA_BACK_M))
            .add(right.scale(LANE_WIDTH_M / 2.0));
        nodes.push(RawNode {
            id: i as u32,
            name: Some(format!("({},{})->({},{})", seg.0[0], seg.0[1], seg.1[0], seg.1[1])),
            pose: Some(CameraPose { position, heading: d_in.y.atan2(d_in.x) }),
            view: ViewSource::Rendered,
            next,
        });
    }

    // Each two-way road once, for drawing; BTreeMap keeps the order stable.
    let mut roads: BTreeMap<([i64; 2], [i64; 2]), ()> = BTreeMap::new();
    for (a, b) in &directed {
        roads.insert(if a <= b { (*a, *b) } else { (*b, *a) }, ());
    }
    let geometry = RoadGeometry {
        segments: roads.keys().map(|(a, b)| RoadSegment { a: to_m(*a), b: to_m(*b) }).collect(),
        lane_width: LANE_WIDTH_M,
        sidewalk_width: SIDEWALK_WIDTH_M,
    };
    Map::from_parts(name.to_string(), file.to_string(), nodes, Some(geometry))
}

fn parse_segment(line: &str) -> Result<([i64; 2], [i64; 2]), String> {
    let parts: Vec<&str> = line.split_whitespace().collect();
    if parts.len() != 3 {
        return Err(format!("{} fields", parts.len()));
    }
    let point = |s: &str| -> Result<[i64; 2], String> {
        let (x, y) = s.split_once(',').ok_or_else(|| format!("`{s}` is not a point `x,y`"))?;
        let num = |v: &str| v.trim().parse::<i64>().map_err(|_| format!("`{v}` is not an integer coordinate"));
        Ok([num(x)?, num(y)?])
    };
    let a = point(parts[0])?;
    let b = point(parts[1])?;
    parts[2].parse::<f64>().map_err(|_| format!("`{}` is not a length", parts[2]))?;
    Ok((a, b))
}
