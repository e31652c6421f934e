//! Town 02 facts from `../shared/data/carla-town02/README.md`, and the loaders' rules.

use super::graph::Distances;
use super::*;

fn town02() -> Map {
    builtin::load("town02").unwrap()
}

#[test]
fn town02_has_32_nodes_and_56_valid_node_actions() {
    let m = town02();
    assert_eq!(m.len(), 32);
    let valid: usize = m.nodes.iter().map(|n| n.next.iter().filter(|t| matches!(t, Target::Node(_))).count()).sum();
    assert_eq!(valid, 56);
    assert_eq!(m.len() * NUM_ACTIONS - valid, 40, "40 node-action pairs leave the road");
    let per_node: Vec<usize> = m.nodes.iter().map(|n| n.next.iter().filter(|t| matches!(t, Target::Node(_))).count()).collect();
    assert_eq!(per_node.iter().filter(|&&k| k == 2).count(), 24, "24 nodes have 2 valid actions");
    assert_eq!(per_node.iter().filter(|&&k| k == 1).count(), 8, "the 8 corner arrivals have 1");
}

#[test]
fn town02_every_pair_reachable_with_the_published_histogram() {
    let d = Distances::of(&town02());
    assert_eq!(d.unreachable_pairs(), 0);
    assert_eq!(d.reachable_pairs().len(), 992);
    assert_eq!(d.histogram(), vec![0, 56, 98, 164, 226, 220, 136, 60, 25, 6, 1]);
    let mean = d.reachable_pairs().iter().map(|&(s, g)| d.get(s as usize, g as usize).unwrap() as f64).sum::<f64>() / 992.0;
    assert!((mean - 4.28).abs() < 0.005, "mean shortest path {mean}");
}

#[test]
fn builtin_town02_is_the_conversion_of_the_committed_planner_file() {
    let converted = planner::parse(builtin::TOWN02_PLANNER, "town02", "x").unwrap();
    let builtin = town02();
    assert_eq!(converted.geometry, builtin.geometry);
    assert_eq!(converted.len(), builtin.len());
    for (a, b) in converted.nodes.iter().zip(&builtin.nodes) {
        assert_eq!((a.id, &a.name, a.next, &a.view), (b.id, &b.name, b.next, &b.view));
        let (pa, pb) = (a.pose.unwrap(), b.pose.unwrap());
        assert_eq!(pa.position, pb.position);
        assert!((pa.heading - pb.heading).abs() < 1e-5);
    }
}

#[test]
fn planner_turns_follow_the_segment_directions() {
    // Node 0 is (0,10)->(0,24): driving south along the west edge into the corner at (0,24),
    // y grows southwards, so the only way on is a left turn to the east, (0,24)->(6,24).
    let m = town02();
    assert_eq!(m.nodes[0].name.as_deref(), Some("(0,10)->(0,24)"));
    let t = m.next(0, Action::Left);
    let Target::Node(j) = t else { panic!("expected a node, got {t:?}") };
    assert_eq!(m.nodes[j].name.as_deref(), Some("(0,24)->(6,24)"));
    assert_eq!(m.next(0, Action::Straight), Target::Offroad);
    assert_eq!(m.next(0, Action::Right), Target::Offroad);
}

#[test]
fn planner_errors_name_the_line() {
    let bad = "h\nh\nh\nh\n25, 25\n0,0 0,10 10\n0,10 zero,0 10\n";
    let e = planner::parse(bad, "t", "bad.txt").unwrap_err().to_string();
    assert!(e.starts_with("bad.txt:7:"), "{e}");
    assert!(e.contains("`zero`"), "{e}");
    let e = planner::parse("h\nh\n", "t", "short.txt").unwrap_err().to_string();
    assert!(e.contains("header"), "{e}");
    let one = "h\nh\nh\nh\n25, 25\n";
    assert!(matches!(planner::parse(one, "t", "e.txt"), Err(MapError::TooFewNodes { count: 0, .. })));
}

const TWO: &str = r#"
name = "two"
[[node]]
id = 3
image = "a.png"
left = 4
straight = "offroad"
right = "offroad"
[[node]]
id = 4
image = "b.png"
left = "offroad"
straight = 3
right = "offroad"
"#;

#[test]
fn dataset_parses_ids_and_targets() {
    let m = dataset::parse(TWO, "two.toml", std::path::Path::new("/maps"), "two").unwrap();
    assert_eq!(m.name, "two");
    assert_eq!(m.next(0, Action::Left), Target::Node(1));
    assert_eq!(m.next(1, Action::Straight), Target::Node(0));
    assert_eq!(m.nodes[0].view, ViewSource::Image("/maps/a.png".into()));
    assert_eq!(m.index_of(4), Some(1));
}

#[test]
fn dataset_errors_name_file_node_and_problem() {
    let p = std::path::Path::new(".");
    let cases = [
        (TWO.replace("left = 4", "forward = 4"), "two.toml: node 3: unknown key `forward`"),
        (TWO.replace("left = 4", "left = 9"), "two.toml: node 3: action `left` leads to unknown node id 9"),
        (TWO.replace("id = 4", "id = 3"), "two.toml: node 3: duplicate node id"),
        (TWO.replace("straight = 3", "straight = \"ditch\""), "two.toml: node 4: `straight` must be a node id or \"offroad\""),
        (TWO.replace("left = \"offroad\"\nstraight = 3", "straight = 3"), "two.toml: node 4: missing `left`"),
        (TWO.replace("image = \"a.png\"\n", ""), "two.toml: node 3: no `image`"),
        (TWO.split("[[node]]\nid = 4").next().unwrap().replace("left = 4", "left = 3"), "two.toml: a map needs at least 2 nodes, found 1"),
        ("name = [".to_string(), "two.toml: "),
        ("colour = 1".to_string(), "two.toml: unknown key `colour`"),
    ];
    for (text, want) in cases {
        let e = dataset::parse(&text, "two.toml", p, "two").unwrap_err().to_string();
        assert!(e.starts_with(want), "got `{e}`, want it to start with `{want}`");
    }
}

#[test]
fn unreachable_pairs_are_counted() {
    // 0 -> 1 only: (0, 1) is reachable, (1, 0) is not.
    let text = TWO.replace("straight = 3", "straight = \"offroad\"");
    let m = dataset::parse(&text, "t.toml", std::path::Path::new("."), "t").unwrap();
    let d = Distances::of(&m);
    assert_eq!(d.reachable_pairs(), vec![(0, 1)]);
    assert_eq!(d.unreachable_pairs(), 1);
}

#[test]
fn round_trip_through_toml_keeps_the_graph() {
    let m = town02();
    let paths: Vec<std::path::PathBuf> = (0..m.len()).map(|i| format!("views/node{i:02}.png").into()).collect();
    let text = dataset::to_toml(&m, &paths);
    let back = dataset::parse(&text, "rt.toml", std::path::Path::new("/d"), "x").unwrap();
    assert_eq!(back.name, m.name);
    assert_eq!(back.geometry, m.geometry);
    for (i, (a, b)) in m.nodes.iter().zip(&back.nodes).enumerate() {
        assert_eq!((a.id, &a.name, a.next), (b.id, &b.name, b.next));
        assert_eq!(b.view, ViewSource::Image(format!("/d/views/node{i:02}.png").into()));
    }
}

#[test]
fn planner_refuses_two_roads_that_count_as_the_same_turn() {
    // Arriving eastwards at (10,0), both roads on are within the straight-on angle.
    let text = "h\nh\nh\nh\n25, 25\n0,0 10,0 10\n10,0 20,1 10\n10,0 20,-1 10\n20,1 0,0 20\n20,-1 0,0 20\n";
    let e = planner::parse(text, "t", "fork.txt").unwrap_err().to_string();
    assert_eq!(e, "fork.txt: node 0: roads to nodes 1 and 2 both count as `straight`; the planner graph is ambiguous here");
}
