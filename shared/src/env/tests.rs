//! The environment's rules: rewards, termination, truncation, and how episodes are drawn.

use std::sync::Arc;

use image::GrayImage;

use super::*;
use crate::map::dataset;

const LINE: &str = r#"
[[node]]
id = 0
image = "x"
left = "offroad"
straight = 1
right = "offroad"
[[node]]
id = 1
image = "x"
left = "offroad"
straight = 2
right = 0
[[node]]
id = 2
image = "x"
left = "offroad"
straight = "offroad"
right = 1
"#;

fn world(text: &str) -> Arc<World> {
    let map = dataset::parse(text, "line.toml", std::path::Path::new("."), "line").unwrap();
    let imgs: Vec<GrayImage> = (0..map.len()).map(|i| GrayImage::from_pixel(4, 2, image::Luma([i as u8]))).collect();
    Arc::new(World::new(map, ViewSet::from_images(2, 4, &imgs)).unwrap())
}

const S: EnvSettings = EnvSettings { step_reward: -0.01, offroad_reward: -5.0, goal_reward: 10.0, max_episode_steps: 3 };

#[test]
fn goal_and_offroad_end_the_episode_with_their_rewards() {
    let mut env = NavEnv::new(world(LINE), S, 0);
    let o = env.reset_to(0, 2);
    assert_eq!((o.state_view()[0], o.goal_view()[0]), (0, 2), "observation shows current and goal views");
    let s = env.step(Action::Straight);
    assert_eq!((s.reward, s.terminated, s.truncated, s.outcome, s.obs.node), (-0.01, false, false, Outcome::Moved, 1));
    let s = env.step(Action::Straight);
    assert_eq!((s.reward, s.terminated, s.outcome, s.obs.node), (10.0 - 0.01, true, Outcome::Goal, 2));

    env.reset_to(1, 2);
    let s = env.step(Action::Left);
    assert_eq!((s.reward, s.terminated, s.truncated, s.outcome, s.obs.node), (-5.0 - 0.01, true, false, Outcome::Offroad, 1));
}

#[test]
fn the_step_limit_truncates_without_terminating() {
    let mut env = NavEnv::new(world(LINE), S, 0);
    env.reset_to(0, 2);
    env.step(Action::Straight); // 0 -> 1
    env.step(Action::Right); // 1 -> 0
    let s = env.step(Action::Straight); // 0 -> 1, third action
    assert!(s.truncated && !s.terminated);
    assert_eq!(env.steps(), 3);
}

#[test]
#[should_panic(expected = "after the episode ended")]
fn stepping_a_finished_episode_is_refused() {
    let mut env = NavEnv::new(world(LINE), S, 0);
    env.reset_to(1, 2);
    env.step(Action::Left);
    env.step(Action::Left);
}

#[test]
fn episodes_draw_distinct_reachable_pairs_uniformly() {
    let w = world(LINE);
    assert_eq!(w.pairs.len(), 6, "on the line every ordered pair is reachable");
    let mut env = NavEnv::new(w.clone(), S, 42);
    let mut counts = std::collections::HashMap::new();
    let n = 6000;
    for _ in 0..n {
        let o = env.reset(None);
        assert_ne!(o.node, o.goal);
        *counts.entry((o.node, o.goal)).or_insert(0usize) += 1;
    }
    assert_eq!(counts.len(), 6);
    for (&pair, &c) in &counts {
        // Each pair has probability 1/6: 1000 expected, standard deviation about 29.
        assert!((850..1150).contains(&c), "pair {pair:?} drawn {c} times of {n}");
    }
}

#[test]
fn unreachable_goals_are_never_drawn() {
    let one_way = LINE.replace("right = 0", "right = \"offroad\"").replace("right = 1", "right = \"offroad\"");
    let w = world(&one_way);
    assert_eq!(w.pairs, vec![(0, 1), (0, 2), (1, 2)]);
    assert_eq!(w.distances.unreachable_pairs(), 3);
    let mut env = NavEnv::new(w, S, 1);
    for _ in 0..200 {
        let o = env.reset(None);
        assert!(o.node < o.goal);
    }
}

#[test]
fn the_same_seed_gives_the_same_episodes() {
    let w = world(LINE);
    let draw = |seed| {
        let mut env = NavEnv::new(w.clone(), S, 0);
        env.reset(Some(seed));
        (0..20).map(|_| {
            let o = env.reset(None);
            (o.node, o.goal)
        }).collect::<Vec<_>>()
    };
    assert_eq!(draw(5), draw(5));
    assert_ne!(draw(5), draw(6));
}

#[test]
fn a_map_with_no_reachable_pair_is_refused() {
    let dead = LINE.replace("straight = 1", "straight = \"offroad\"").replace("straight = 2", "straight = \"offroad\"").replace("right = 0", "right = \"offroad\"").replace("right = 1", "right = \"offroad\"");
    let map = dataset::parse(&dead, "dead.toml", std::path::Path::new("."), "dead").unwrap();
    let imgs: Vec<GrayImage> = (0..3).map(|_| GrayImage::new(4, 2)).collect();
    let e = World::new(map, ViewSet::from_images(2, 4, &imgs)).unwrap_err().to_string();
    assert!(e.starts_with("dead.toml: no (start, goal) pair"), "{e}");
}

#[test]
fn town02_world_loads_from_the_default_config() {
    let cfg = crate::config::Config::default_config();
    let w = World::from_config(&cfg).unwrap();
    assert_eq!(w.views.len(), 32);
    assert_eq!((w.views.height, w.views.width), (256, 691));
    assert_eq!(w.pairs.len(), 992);
    assert!(w.views.identical_pairs().is_empty(), "no two Town 02 nodes look the same");
    assert!(w.summary().contains("32 nodes, 56 of 96 node-action pairs lead to a node, 992 (start, goal) pairs, 0 left out"), "{}", w.summary());
}
