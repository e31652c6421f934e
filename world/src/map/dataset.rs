//! The project's own map format (TOML), also the format for image datasets captured in a
//! simulator or from a real car:
//!
//! ```toml
//! name = "example"
//! [geometry]                       # optional: roads to render views from
//! lane_width = 3.5
//! sidewalk_width = 2.5
//! segments = [[0.0, 0.0, 50.0, 0.0]]   # x1, y1, x2, y2 in metres (y southwards)
//!
//! [[node]]
//! id = 0
//! name = "north lane"              # optional
//! image = "views/node00.png"       # relative to this file; optional when geometry and pose exist
//! pose = [40.5, 1.75, 0.0]         # optional: x, y (metres), heading (degrees)
//! left = 1                         # a node id, or "offroad"
//! straight = "offroad"
//! right = 2
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::geometry::{CameraPose, RoadGeometry, RoadSegment, Vec2};
use super::{Action, Map, MapError, RawNode, RawTarget, Target, ViewSource, NUM_ACTIONS};

pub fn load(path: &Path) -> Result<Map, MapError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| MapError::Io { file: file.clone(), source: e })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let default_name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    parse(&text, &file, base, &default_name)
}

/// Parses map TOML; image paths are taken relative to `base`.
pub fn parse(text: &str, file: &str, base: &Path, default_name: &str) -> Result<Map, MapError> {
    let fmt = |message: String| MapError::Format { file: file.into(), message };
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| fmt(e.message().to_string()))?;
    for key in table.keys() {
        if !["name", "geometry", "node"].contains(&key.as_str()) {
            return Err(fmt(format!("unknown key `{key}` (expected `name`, `geometry` or `[[node]]` tables)")));
        }
    }
    let name = match table.get("name") {
        None => default_name.to_string(),
        Some(toml::Value::String(s)) => s.clone(),
        Some(_) => return Err(fmt("`name` must be a string".into())),
    };
    let geometry = table.get("geometry").map(|g| parse_geometry(g, file)).transpose()?;
    let nodes = match table.get("node") {
        None => Vec::new(),
        Some(toml::Value::Array(a)) => a.clone(),
        Some(_) => return Err(fmt("`node` must be an array of tables, written `[[node]]`".into())),
    };
    let mut raw = Vec::with_capacity(nodes.len());
    for (i, n) in nodes.iter().enumerate() {
        raw.push(parse_node(n, i, file, base)?);
    }
    Map::from_parts(name, file.to_string(), raw, geometry)
}

fn parse_geometry(v: &toml::Value, file: &str) -> Result<RoadGeometry, MapError> {
    let fmt = |message: String| MapError::Format { file: file.into(), message: format!("[geometry]: {message}") };
    let t = v.as_table().ok_or_else(|| fmt("must be a table".into()))?;
    for key in t.keys() {
        if !["lane_width", "sidewalk_width", "segments"].contains(&key.as_str()) {
            return Err(fmt(format!("unknown key `{key}` (expected lane_width, sidewalk_width, segments)")));
        }
    }
    let positive = |key: &str| -> Result<f32, MapError> {
        match t.get(key).and_then(as_f32) {
            Some(x) if x > 0.0 && x.is_finite() => Ok(x),
            _ => Err(fmt(format!("`{key}` must be a positive number of metres"))),
        }
    };
    let lane_width = positive("lane_width")?;
    let sidewalk_width = positive("sidewalk_width")?;
    let segs = t.get("segments").and_then(|s| s.as_array()).ok_or_else(|| fmt("`segments` must be an array of [x1, y1, x2, y2]".into()))?;
    let mut segments = Vec::with_capacity(segs.len());
    for (i, s) in segs.iter().enumerate() {
        let xs: Option<Vec<f32>> = s.as_array().map(|a| a.iter().filter_map(as_f32).collect());
        match xs {
            Some(x) if x.len() == 4 && s.as_array().map(|a| a.len()) == Some(4) => {
                segments.push(RoadSegment { a: Vec2::new(x[0], x[1]), b: Vec2::new(x[2], x[3]) })
            }
            _ => return Err(fmt(format!("segments[{i}] must be four numbers [x1, y1, x2, y2]"))),
        }
    }
    Ok(RoadGeometry { segments, lane_width, sidewalk_width })
}

fn parse_node(v: &toml::Value, position: usize, file: &str, base: &Path) -> Result<RawNode, MapError> {
    let t = v.as_table().ok_or_else(|| MapError::Format {
        file: file.into(),
        message: format!("node #{} must be a table", position + 1),
    })?;
    let id = match t.get("id").and_then(|x| x.as_integer()) {
        Some(i) if (0..=u32::MAX as i64).contains(&i) => i as u32,
        _ => {
            return Err(MapError::Node {
                file: file.into(),
                node: format!("#{}", position + 1),
                message: "`id` must be a non-negative integer".into(),
            })
        }
    };
    let err = |message: String| MapError::Node { file: file.into(), node: id.to_string(), message };
    let mut next = [RawTarget::Offroad; NUM_ACTIONS];
    let mut seen = [false; NUM_ACTIONS];
    let (mut name, mut image, mut pose) = (None, None, None);
    for (key, value) in t {
        match key.as_str() {
            "id" => {}
            "name" => name = Some(value.as_str().ok_or_else(|| err("`name` must be a string".into()))?.to_string()),
            "image" => {
                let p = value.as_str().ok_or_else(|| err("`image` must be a path string".into()))?;
                image = Some(base.join(p));
            }
            "pose" => {
                let xs: Vec<f32> = value.as_array().map(|a| a.iter().filter_map(as_f32).collect()).unwrap_or_default();
                if xs.len() != 3 || value.as_array().map(|a| a.len()) != Some(3) {
                    return Err(err("`pose` must be [x, y, heading_degrees]".into()));
                }
                pose = Some(CameraPose { position: Vec2::new(xs[0], xs[1]), heading: xs[2].to_radians() });
            }
            action => {
                let a = Action::from_name(action).ok_or_else(|| {
                    err(format!("unknown key `{action}`: actions are `left`, `straight` and `right`; other keys are id, name, image, pose"))
                })?;
                seen[a.index()] = true;
                next[a.index()] = match value {
                    toml::Value::String(s) if s == "offroad" => RawTarget::Offroad,
                    toml::Value::Integer(i) if (0..=u32::MAX as i64).contains(i) => RawTarget::Node(*i as u32),
                    other => return Err(err(format!("`{action}` must be a node id or \"offroad\", got {other}"))),
                };
            }
        }
    }
    if let Some(missing) = Action::ALL.iter().find(|a| !seen[a.index()]) {
        return Err(err(format!("missing `{}` (a node id or \"offroad\")", missing.name())));
    }
    let view = match image {
        Some(p) => ViewSource::Image(p),
        None => ViewSource::Rendered,
    };
    Ok(RawNode { id, name, pose, view, next })
}

fn as_f32(v: &toml::Value) -> Option<f32> {
    match v {
        toml::Value::Float(f) => Some(*f as f32),
        toml::Value::Integer(i) => Some(*i as f32),
        _ => None,
    }
}

/// Writes `map` in this format, with node `i`'s image at `image_paths[i]` (relative to the
/// TOML file), geometry and poses included so that overview pictures keep their layout.
pub fn to_toml(map: &Map, image_paths: &[PathBuf]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# navrl map, written from {}", map.source);
    let _ = writeln!(s, "name = {}", toml::Value::String(map.name.clone()));
    if let Some(g) = &map.geometry {
        let _ = writeln!(s, "\n[geometry]\nlane_width = {:?}\nsidewalk_width = {:?}\nsegments = [", g.lane_width, g.sidewalk_width);
        for seg in &g.segments {
            let _ = writeln!(s, "  [{:?}, {:?}, {:?}, {:?}],", seg.a.x, seg.a.y, seg.b.x, seg.b.y);
        }
        s.push_str("]\n");
    }
    for (i, n) in map.nodes.iter().enumerate() {
        let _ = writeln!(s, "\n[[node]]\nid = {}", n.id);
        if let Some(name) = &n.name {
            let _ = writeln!(s, "name = {}", toml::Value::String(name.clone()));
        }
        if let Some(p) = image_paths.get(i) {
            let _ = writeln!(s, "image = {}", toml::Value::String(p.to_string_lossy().replace('\\', "/")));
        }
        if let Some(p) = n.pose {
            let _ = writeln!(s, "pose = [{:?}, {:?}, {:?}]", p.position.x, p.position.y, p.heading.to_degrees());
        }
        for a in Action::ALL {
            match n.next[a.index()] {
                Target::Offroad => {
                    let _ = writeln!(s, "{} = \"offroad\"", a.name());
                }
                Target::Node(j) => {
                    let _ = writeln!(s, "{} = {}", a.name(), map.nodes[j].id);
                }
            }
        }
    }
    s
}
