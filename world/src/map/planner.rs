//! CARLA planner files (`PythonClient/carla/planner/TownXX.txt`, the 0.8-era planner): five
//! header lines, then one directed road segment per line, `x1,y1 x2,y2 length`, in grid units.
//!
//! Conversion: every directed segment u→v is one node (the lane arriving at junction v); at
//! that node each outgoing segment v→w with w ≠ u (no U-turns) is classified as a left,
//! straight or right turn from the two directions, and the remaining actions leave the road.
//! Grid y grows southwards as in CARLA's top-down view, so a clockwise turn is a right turn.

use std::collections::{BTreeMap, HashMap};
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

/// A directed road segment `from -> to` between two junctions, in grid units.
pub type Segment = ([i64; 2], [i64; 2]);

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
    let mut directed: Vec<Segment> = Vec::new();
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

    let links = successors(&directed).map_err(|a| MapError::Node {
        file: file.into(),
        node: a.node.to_string(),
        message: format!(
            "roads to nodes {} and {} both count as `{}`; the planner graph is ambiguous here",
            a.first,
            a.second,
            a.action.name()
        ),
    })?;
    let mut nodes = Vec::with_capacity(directed.len());
    for (i, (seg, link)) in directed.iter().zip(&links).enumerate() {
        let d_in = direction(seg);
        let next = link.map(|t| t.map_or(RawTarget::Offroad, |j| RawTarget::Node(j as u32)));
        let right = Vec2::new(-d_in.y, d_in.x);
        let position = metres(seg.1)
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
        segments: roads.keys().map(|(a, b)| RoadSegment { a: metres(*a), b: metres(*b) }).collect(),
        lane_width: LANE_WIDTH_M,
        sidewalk_width: SIDEWALK_WIDTH_M,
    };
    Map::from_parts(name.to_string(), file.to_string(), nodes, Some(geometry))
}

/// Two roads out of one junction that count as the same turn for the lane `node` arriving there.
pub(crate) struct Ambiguous {
    pub node: usize,
    pub action: Action,
    pub first: usize,
    pub second: usize,
}

/// Where each action leads from every directed segment (the lane arriving at the segment's end):
/// the index of the outgoing segment, or `None` off the road. Every way out of the junction
/// except straight back (a U-turn) is a left, straight or right turn by the angle between the
/// two directions. Shared by [`parse`] and the town generator, so both read turns alike.
pub(crate) fn successors(directed: &[Segment]) -> Result<Vec<[Option<usize>; NUM_ACTIONS]>, Ambiguous> {
    // Outgoing segments by start point, in file order, so the first of two clashing roads is
    // the one named first.
    let mut leaving: HashMap<[i64; 2], Vec<usize>> = HashMap::new();
    for (j, s) in directed.iter().enumerate() {
        leaving.entry(s.0).or_default().push(j);
    }
    let mut links = Vec::with_capacity(directed.len());
    for (i, seg) in directed.iter().enumerate() {
        let d_in = direction(seg);
        let mut next = [None; NUM_ACTIONS];
        for &j in leaving.get(&seg.1).map_or(&[][..], Vec::as_slice) {
            let out = &directed[j];
            if out.1 == seg.0 {
                continue;
            }
            let d_out = direction(out);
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
            if let Some(first) = next[action.index()] {
                return Err(Ambiguous { node: i, action, first, second: j });
            }
            next[action.index()] = Some(j);
        }
        links.push(next);
    }
    Ok(links)
}

fn metres(p: [i64; 2]) -> Vec2 {
    Vec2::new(p[0] as f32 * METRES_PER_UNIT, p[1] as f32 * METRES_PER_UNIT)
}

/// Unit direction of a segment, in metres (so the turn angles are those of the drawn roads).
fn direction(s: &Segment) -> Vec2 {
    metres(s.1).sub(metres(s.0)).normalized()
}

fn parse_segment(line: &str) -> Result<Segment, String> {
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
