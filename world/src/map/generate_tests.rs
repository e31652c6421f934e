//! The generator is deterministic, always gives a strongly connected town that really differs
//! from the full grid, round-trips through its planner file, and names what a bad spec lacks.

use std::collections::HashSet;

use super::*;
use crate::map::graph::Distances;
use crate::map::Target;

fn spec(cols: u32, rows: u32, seed: u64) -> TownSpec {
    TownSpec { cols, rows, seed }
}

/// The directed segments of a planner text, as written.
fn segments(text: &str) -> Vec<Segment> {
    let point = |s: &str| {
        let (x, y) = s.split_once(',').unwrap();
        [x.parse().unwrap(), y.parse().unwrap()]
    };
    text.lines()
        .skip(5)
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (point(f[0]), point(f[1]))
        })
        .collect()
}

#[test]
fn same_spec_same_text_other_seed_other_text() {
    for s in [spec(2, 2, 1), spec(8, 8, 3), spec(5, 3, 42)] {
        assert_eq!(planner_text(&s), planner_text(&s), "{s}");
        assert_ne!(planner_text(&s), planner_text(&TownSpec { seed: s.seed + 1, ..s }), "{s}");
    }
    assert!(planner_text(&spec(8, 8, 3)).starts_with("# navrl generated town generate:8x8:seed=3:"));
}

#[test]
fn every_node_reaches_every_other_for_many_sizes_and_seeds() {
    let mut cases: Vec<TownSpec> = (2..=8).flat_map(|n| (1..=20).map(move |seed| spec(n, n, seed))).collect();
    cases.extend([spec(2, 7, 1), spec(7, 2, 1), spec(3, 5, 9), spec(16, 16, 1), spec(2, 16, 1), spec(16, 2, 5)]);
    for s in cases {
        let m = generate(&s).unwrap_or_else(|e| panic!("{s}: {e}"));
        let n = m.len();
        let d = Distances::of(&m);
        assert_eq!(d.reachable_pairs().len(), n * (n - 1), "{s}: {} pairs unreachable", d.unreachable_pairs());
        for node in &m.nodes {
            assert!(node.next.iter().any(|t| matches!(t, Target::Node(_))), "{s}: node {} is a dead end", node.id);
        }
    }
}

#[test]
fn the_full_grids_the_generator_starts_from_are_strongly_connected() {
    for cols in MIN_BLOCKS..=MAX_BLOCKS {
        for rows in MIN_BLOCKS..=MAX_BLOCKS {
            assert!(strongly_connected(&Town::grid(&spec(cols, rows, 1)).directed()), "{cols}x{rows}");
        }
    }
    // A single block's ring is two one-way loops without U-turns: why sizes start at 2.
    assert!(!strongly_connected(&Town::grid(&spec(1, 1, 1)).directed()));
}

/// Roads of the full grid that the text removed, and those it made one-way.
fn changes(s: &TownSpec) -> (usize, usize, usize) {
    let grid = Town::grid(s).roads;
    let lanes: HashSet<Segment> = segments(&planner_text(s)).into_iter().collect();
    assert!(lanes.len() < 2 * grid.len(), "{s}: fewer lanes than the full grid's");
    let removed = grid.iter().filter(|(a, b)| !lanes.contains(&(*a, *b)) && !lanes.contains(&(*b, *a))).count();
    let one_way = grid.iter().filter(|(a, b)| lanes.contains(&(*a, *b)) != lanes.contains(&(*b, *a))).count();
    (grid.len(), removed, one_way)
}

#[test]
fn roads_are_removed_and_made_one_way_at_about_the_set_fractions() {
    for (n, seed) in (4..=8).flat_map(|n| (1..=10).map(move |seed| (n, seed))) {
        let s = spec(n, n, seed);
        let (roads, removed, one_way) = changes(&s);
        let removed_share = removed as f64 / roads as f64;
        let one_way_share = one_way as f64 / (roads - removed) as f64;
        assert!((0.15..=0.25).contains(&removed_share), "{s}: {removed} of {roads} roads removed");
        assert!((0.15..=0.25).contains(&one_way_share), "{s}: {one_way} of {} roads one-way", roads - removed);
    }
    // The smallest towns cannot change as much, but still lose roads and gain one-way ones.
    for s in (1..=10).flat_map(|seed| [spec(2, 2, seed), spec(3, 3, seed), spec(2, 5, seed)]) {
        let (roads, removed, one_way) = changes(&s);
        assert!(removed >= 1 && one_way >= 1, "{s}: {removed} of {roads} roads removed, {one_way} one-way");
    }
}

#[test]
fn the_planner_file_loads_back_as_the_same_map() {
    let dir = tempfile::tempdir().unwrap();
    for s in [spec(4, 4, 2), spec(8, 6, 7)] {
        let path = dir.path().join(format!("town-{}x{}.txt", s.cols, s.rows));
        std::fs::write(&path, planner_text(&s)).unwrap();
        let back = Map::load(path.to_str().unwrap()).unwrap();
        let made = generate(&s).unwrap();
        assert_eq!(back.geometry, made.geometry, "{s}");
        assert_eq!(back.len(), made.len(), "{s}");
        for (a, b) in back.nodes.iter().zip(&made.nodes) {
            assert_eq!((a.id, &a.name, a.next, a.pose, &a.view), (b.id, &b.name, b.next, b.pose, &b.view), "{s}");
        }
    }
}

#[test]
fn map_load_reads_generate_specs() {
    let m = Map::load("generate:4x4:seed=2").unwrap();
    assert_eq!(m.name, "generated-4x4-seed2");
    assert_eq!(m.source, "generate:4x4:seed=2");
    assert_eq!(m, generate(&spec(4, 4, 2)).unwrap());
    let default_seed = Map::load("generate:4x4").unwrap();
    assert_eq!((default_seed.name.as_str(), default_seed.source.as_str()), ("generated-4x4-seed1", "generate:4x4:seed=1"));
    assert!(matches!(Map::load("generate:4x1"), Err(MapError::TownSpec { .. })));
}

#[test]
fn specs_parse_with_the_default_seed_and_print_canonically() {
    assert_eq!(TownSpec::parse("generate:8x8").unwrap(), spec(8, 8, DEFAULT_SEED));
    assert_eq!(TownSpec::parse("generate:8x8:seed=3").unwrap(), spec(8, 8, 3));
    assert_eq!(TownSpec::parse("generate:2x16:seed=0").unwrap(), spec(2, 16, 0));
    assert_eq!(TownSpec::parse("generate:16x2:seed=18446744073709551615").unwrap(), spec(16, 2, u64::MAX));
    let s = spec(5, 3, 9);
    assert_eq!(s.to_string(), "generate:5x3:seed=9");
    assert_eq!(TownSpec::parse(&s.to_string()).unwrap(), s);
    assert!(is_spec("generate:5x3") && !is_spec("builtin:town02") && !is_spec("maps/generate.txt"));
}

#[test]
fn bad_specs_name_the_spec_and_what_was_expected() {
    let cases = [
        ("generate:0x3", "blocks across must be in 2..=16, got 0"),
        ("generate:3x17", "blocks down must be in 2..=16, got 17"),
        ("generate:8", "expected the town's size as NxM blocks, got `8`"),
        ("generate:", "expected the town's size as NxM blocks, got ``"),
        ("generate:8xeight", "blocks down must be a whole number, got `eight`"),
        ("generate:-1x4", "blocks across must be a whole number, got `-1`"),
        ("generate:8x8:seed=x", "the seed must be a whole number from 0 to 18446744073709551615, got `x`"),
        ("generate:8x8:seed=", "the seed must be a whole number from 0 to 18446744073709551615, got ``"),
        ("generate:8x8:foo=1", "unknown option `foo=1` (the only option is seed=S)"),
        ("generate:8x8:seed=1:seed=2", "`seed` is given twice"),
        ("generated:8x8", "starts with `generate:`"),
    ];
    for (text, want) in cases {
        let e = TownSpec::parse(text).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{text}: ")), "{text}: `{e}` does not name the spec");
        assert!(e.contains(want), "{text}: `{e}` does not say `{want}`");
        assert!(e.contains("expected generate:NxM or generate:NxM:seed=S, with N and M blocks in 2..=16"), "{text}: `{e}`");
    }
}

