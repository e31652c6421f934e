//! Seeded towns larger than Town 02: `generate:NxM[:seed=S]` is a grid of N x M blocks (so
//! (N+1) x (M+1) junctions) with some roads taken out and some made one-way, written as a CARLA
//! planner file ([`planner_text`]) and loaded through the same reader as CARLA's own
//! ([`generate`]), so a generated town is exactly the map its planner file gives.
//!
//! The layout starts from the full two-way grid. A seeded generator (ChaCha8) draws an order of
//! the roads for removal and another for one-way traffic, and tries them in turn, one removal
//! then one one-way road, keeping each change only if every node (a lane arriving at a
//! junction) can still reach every other through left, straight and right turns, until
//! [`REMOVED_FRACTION`] of the roads are gone and [`ONE_WAY_FRACTION`] of the rest are one-way
//! (or no candidate is left; small towns take fewer changes). The rule is checked on the turns
//! the planner reader itself derives (`planner::successors`), so U-turns are impossible exactly
//! as in the environment: a lane into a junction whose only way on is back is a dead end, and a
//! change that makes one is refused. Same spec, same text, byte for byte.
//!
//! The planner file's five header lines are comments naming the spec and the changes, except
//! the fifth, which gives the grid's size in units as CARLA's files do.

use std::fmt::{self, Write as _};

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::planner::{self, Segment};
use super::{Map, MapError};

/// What a map spec starts with to ask for a generated town.
pub const PREFIX: &str = "generate:";
/// Blocks across and down: at least 2 (a single block's ring cannot be driven both ways without
/// U-turns), at most 16 (about 800 nodes).
pub const MIN_BLOCKS: u32 = 2;
pub const MAX_BLOCKS: u32 = 16;
pub const DEFAULT_SEED: u64 = 1;
/// Side of a block in planner units (48 m at [`planner::METRES_PER_UNIT`]): Town 02's shortest
/// roads between junctions; its others are 7 to 11 units.
pub const BLOCK_UNITS: i64 = 6;
/// Share of the grid's roads taken out (fewer where connectivity forbids more).
pub const REMOVED_FRACTION: f64 = 0.2;
/// Share of the two-way roads left after removal that become one-way.
pub const ONE_WAY_FRACTION: f64 = 0.2;

/// A generated town: `cols` x `rows` blocks laid out from `seed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TownSpec {
    pub cols: u32,
    pub rows: u32,
    pub seed: u64,
}

impl TownSpec {
    /// Reads `generate:NxM` or `generate:NxM:seed=S` (N, M in 2..=16; seed 1 when not given).
    pub fn parse(spec: &str) -> Result<TownSpec, MapError> {
        let bad = |message: String| MapError::TownSpec { spec: spec.to_string(), message: format!("{message}; {}", syntax()) };
        let rest = spec.strip_prefix(PREFIX).ok_or_else(|| bad(format!("a generated town's spec starts with `{PREFIX}`")))?;
        let mut parts = rest.split(':');
        let size = parts.next().unwrap_or_default();
        let (cols, rows) =
            size.split_once('x').ok_or_else(|| bad(format!("expected the town's size as NxM blocks, got `{size}`")))?;
        let blocks = |text: &str, what: &str| -> Result<u32, MapError> {
            let n: u32 = text.parse().map_err(|_| bad(format!("blocks {what} must be a whole number, got `{text}`")))?;
            if (MIN_BLOCKS..=MAX_BLOCKS).contains(&n) {
                Ok(n)
            } else {
                Err(bad(format!("blocks {what} must be in {MIN_BLOCKS}..={MAX_BLOCKS}, got {n}")))
            }
        };
        let (cols, rows) = (blocks(cols, "across")?, blocks(rows, "down")?);
        let mut seed = None;
        for option in parts {
            match option.split_once('=') {
                Some(("seed", _)) if seed.is_some() => return Err(bad("`seed` is given twice".into())),
                Some(("seed", value)) => {
                    let s = value.parse::<u64>().map_err(|_| bad(format!("the seed must be a whole number from 0 to {}, got `{value}`", u64::MAX)))?;
                    seed = Some(s);
                }
                _ => return Err(bad(format!("unknown option `{option}` (the only option is seed=S)"))),
            }
        }
        Ok(TownSpec { cols, rows, seed: seed.unwrap_or(DEFAULT_SEED) })
    }

    /// The map's name, `generated-NxM-seedS`.
    pub fn name(&self) -> String {
        format!("generated-{}x{}-seed{}", self.cols, self.rows, self.seed)
    }
}

/// The canonical spec, `generate:NxM:seed=S` (the seed always written).
impl fmt::Display for TownSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{PREFIX}{}x{}:seed={}", self.cols, self.rows, self.seed)
    }
}

fn syntax() -> String {
    format!("expected {PREFIX}NxM or {PREFIX}NxM:seed=S, with N and M blocks in {MIN_BLOCKS}..={MAX_BLOCKS} and S a whole number")
}

/// Whether `spec` asks for a generated town (and so names no file).
pub fn is_spec(spec: &str) -> bool {
    spec.starts_with(PREFIX)
}

/// The generated town as a map, named `generated-NxM-seedS`, with the canonical spec as its
/// source.
pub fn generate(spec: &TownSpec) -> Result<Map, MapError> {
    planner::parse(&planner_text(spec), &spec.name(), &spec.to_string())
}

/// The town as a CARLA planner file: five header lines, then `x1,y1 x2,y2 length` per lane.
pub fn planner_text(spec: &TownSpec) -> String {
    let town = Town::laid_out(spec);
    let (removed, one_way) = (town.count(|l| l == Lanes::None), town.count(|l| matches!(l, Lanes::Forward | Lanes::Backward)));
    let total = town.roads.len();
    let mut text = String::new();
    // Writing to a String cannot fail.
    let _ = writeln!(
        text,
        "# navrl generated town {spec}: {} x {} blocks of {BLOCK_UNITS} units ({} m)",
        spec.cols,
        spec.rows,
        BLOCK_UNITS as f32 * planner::METRES_PER_UNIT
    );
    let _ = writeln!(text, "# {removed} of the grid's {total} roads removed, {one_way} of the other {} one-way", total - removed);
    let _ = writeln!(text, "# every lane reaches every other by left, straight and right turns (no U-turns)");
    let _ = writeln!(text, "# one directed segment per line: x1,y1 x2,y2 length, in units, y southwards");
    let _ = writeln!(text, "{}, {}", spec.cols as i64 * BLOCK_UNITS + 1, spec.rows as i64 * BLOCK_UNITS + 1);
    for (a, b) in town.directed() {
        let _ = writeln!(text, "{},{} {},{} {BLOCK_UNITS}", a[0], a[1], b[0], b[1]);
    }
    text
}

/// Which lanes a road between two neighbouring junctions `a` and `b` (`a` north or west of `b`)
/// keeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lanes {
    Both,
    /// One-way from `a` to `b`.
    Forward,
    /// One-way from `b` to `a`.
    Backward,
    /// The road is gone.
    None,
}

/// A town's roads in planner units and what each of them keeps.
struct Town {
    roads: Vec<Segment>,
    lanes: Vec<Lanes>,
}

impl Town {
    /// Every junction's road east and road south, junctions row by row from the north-west.
    fn grid(spec: &TownSpec) -> Town {
        let (cols, rows) = (spec.cols as i64, spec.rows as i64);
        let at = |i: i64, j: i64| [i * BLOCK_UNITS, j * BLOCK_UNITS];
        let mut roads = Vec::new();
        for j in 0..=rows {
            for i in 0..=cols {
                if i < cols {
                    roads.push((at(i, j), at(i + 1, j)));
                }
                if j < rows {
                    roads.push((at(i, j), at(i, j + 1)));
                }
            }
        }
        let lanes = vec![Lanes::Both; roads.len()];
        Town { roads, lanes }
    }

    /// The seeded layout: removals and one-way roads in turn, each kept only where the town stays
    /// strongly connected. Taking turns matters in small towns, where few changes pass: all the
    /// removals first would leave no road that can become one-way.
    fn laid_out(spec: &TownSpec) -> Town {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let mut town = Town::grid(spec);
        let total = town.roads.len();
        let (removals, one_ways) = (share(total, REMOVED_FRACTION), share(total - share(total, REMOVED_FRACTION), ONE_WAY_FRACTION));
        let mut to_remove = shuffled(total, &mut rng);
        let mut to_one_way = shuffled(total, &mut rng);
        let (mut removed, mut one_way) = (0, 0);
        loop {
            let remove = removed < removals && town.change_next(&mut rng, &mut to_remove, |_| vec![Lanes::None]);
            // Either direction will do: the drawn one first, then the other.
            let make_one_way = one_way < one_ways
                && town.change_next(&mut rng, &mut to_one_way, |rng| {
                    if rng.random_bool(0.5) {
                        vec![Lanes::Forward, Lanes::Backward]
                    } else {
                        vec![Lanes::Backward, Lanes::Forward]
                    }
                });
            removed += remove as usize;
            one_way += make_one_way as usize;
            if !remove && !make_one_way {
                break town;
            }
        }
    }

    /// Takes candidates off the end of `queue` until one two-way road takes one of its
    /// `choices` and the town stays strongly connected; false once the queue is empty.
    fn change_next(
        &mut self,
        rng: &mut ChaCha8Rng,
        queue: &mut Vec<usize>,
        choices: impl Fn(&mut ChaCha8Rng) -> Vec<Lanes>,
    ) -> bool {
        while let Some(road) = queue.pop() {
            if self.lanes[road] != Lanes::Both {
                continue;
            }
            for lanes in choices(rng) {
                self.lanes[road] = lanes;
                if strongly_connected(&self.directed()) {
                    return true;
                }
            }
            self.lanes[road] = Lanes::Both;
        }
        false
    }

    /// The lanes as directed segments, road by road (a two-way road's `a -> b` lane first).
    fn directed(&self) -> Vec<Segment> {
        let mut out = Vec::with_capacity(2 * self.roads.len());
        for (&(a, b), lanes) in self.roads.iter().zip(&self.lanes) {
            match lanes {
                Lanes::Both => out.extend([(a, b), (b, a)]),
                Lanes::Forward => out.push((a, b)),
                Lanes::Backward => out.push((b, a)),
                Lanes::None => {}
            }
        }
        out
    }

    fn count(&self, pick: impl Fn(Lanes) -> bool) -> usize {
        self.lanes.iter().filter(|&&l| pick(l)).count()
    }
}

/// `0..n` in a seeded order.
fn shuffled(n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    v.shuffle(rng);
    v
}

fn share(n: usize, fraction: f64) -> usize {
    (n as f64 * fraction).round() as usize
}

/// Whether every lane reaches every other through the planner's turns, and no junction offers
/// two roads for one action (which the planner reader refuses). One search forwards and one
/// backwards from a single node: all nodes reach it and it reaches all of them.
fn strongly_connected(directed: &[Segment]) -> bool {
    let Ok(links) = planner::successors(directed) else {
        return false;
    };
    let forward: Vec<Vec<usize>> = links.iter().map(|l| l.iter().flatten().copied().collect()).collect();
    let mut backward = vec![Vec::new(); forward.len()];
    for (u, outs) in forward.iter().enumerate() {
        for &v in outs {
            backward[v].push(u);
        }
    }
    forward.len() >= 2 && reaches_all(&forward) && reaches_all(&backward)
}

fn reaches_all(adjacent: &[Vec<usize>]) -> bool {
    let mut seen = vec![false; adjacent.len()];
    let mut stack = vec![0];
    seen[0] = true;
    let mut count = 1;
    while let Some(u) = stack.pop() {
        for &v in &adjacent[u] {
            if !seen[v] {
                seen[v] = true;
                count += 1;
                stack.push(v);
            }
        }
    }
    count == adjacent.len()
}

#[cfg(test)]
#[path = "generate_tests.rs"]
mod tests;
