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

const S: EnvSettings = EnvSettings { step_reward: -0.01, offroad_reward: -5.0, goal_reward: 10.0, max_episode_steps: 3, success: SuccessRule::BelowActions(10) };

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
    let cfg = crate::config::WorldConfig::default_config();
    let w = World::from_config(&cfg).unwrap();
    assert_eq!(w.views.len(), 32);
    assert_eq!((w.views.height, w.views.width), (256, 691));
    assert_eq!(w.pairs.len(), 992);
    assert!(w.views.identical_pairs().is_empty(), "no two Town 02 nodes look the same");
    assert!(w.summary().contains("32 nodes, 56 of 96 node-action pairs lead to a node, 992 (start, goal) pairs, 0 left out"), "{}", w.summary());
}

/// The example planner map (rendered views) at a small size, with `sets` applied.
fn rendered_world(sets: &[&str]) -> Arc<World> {
    let mut cfg = crate::config::WorldConfig::default_config();
    let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/example/two_blocks_planner.txt");
    cfg.set(&format!("env.map={}", map.display())).unwrap();
    // 32x86 views, as tests/fixtures/configs/tiny.toml sets them.
    cfg.set("env.image_height=32").unwrap();
    cfg.set("env.image_width=86").unwrap();
    cfg.set("env.max_episode_steps=12").unwrap();
    for s in sets {
        cfg.set(s).unwrap();
    }
    Arc::new(World::from_config(&cfg).unwrap())
}

fn settings() -> EnvSettings {
    EnvSettings { max_episode_steps: 20, ..S }
}

fn stored(s: &Shown) -> usize {
    match s {
        Shown::Stored(i) => *i,
        Shown::Fresh { .. } => panic!("a stored picture was expected"),
    }
}

#[test]
fn variants_store_k_pictures_per_node_and_split_and_visits_draw_from_their_own_block() {
    let w = rendered_world(&["env.appearance=variants", "env.variants=3"]);
    let n = w.map.len();
    assert_eq!(w.views.len(), n * (1 + 2 * 3), "reference, seen and unseen variants");
    for (split, block) in [(Split::TRAIN, 0), (Split::UNSEEN_CONDITIONS, 1)] {
        let mut env = NavEnv::with_split(w.clone(), settings(), 5, split);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let o = env.reset(None);
            let i = stored(&o.state);
            let first = n + block * n * 3 + o.node * 3;
            assert!((first..first + 3).contains(&i), "{:?}: node {} shown as view {i}", split, o.node);
            assert_eq!(stored(&o.goal_shown), o.goal, "goal_condition = reference: the reference view");
            seen.insert(i);
        }
        assert!(seen.len() > n, "visits draw different variants");
    }
    // Variants differ from each other and from the reference.
    let v = |i: usize| w.views.view(i).to_vec();
    assert_ne!(v(n), v(n + 1));
    assert_ne!(v(0), v(n));
}

#[test]
fn per_visit_pictures_are_new_at_every_visit_and_the_same_for_the_same_seed() {
    let w = rendered_world(&["env.appearance=per_visit", "env.goal_condition=random"]);
    let run = |seed: u64| {
        let mut env = NavEnv::new(w.clone(), settings(), seed);
        let mut out = Vec::new();
        let o = env.reset(None);
        out.push((o.state_view().to_vec(), o.goal_view().to_vec()));
        for a in [Action::Straight, Action::Left, Action::Right, Action::Straight] {
            let s = env.step(a);
            out.push((s.obs.state_view().to_vec(), s.obs.goal_view().to_vec()));
            if s.terminated || s.truncated {
                break;
            }
        }
        out
    };
    let a = run(3);
    assert_eq!(a, run(3), "same seed, same pictures");
    assert_ne!(a, run(4));
    for (i, (s, g)) in a.iter().enumerate() {
        assert!(matches!(w.views.len(), l if l == w.map.len()), "per_visit stores nothing beyond the reference views");
        for (t, _) in a.iter().skip(i + 1) {
            assert_ne!(s, t, "no two observations repeat");
        }
        assert_eq!(g, &a[0].1, "the goal's picture stays for the episode");
    }
    let goal_node = NavEnv::new(w.clone(), settings(), 3).reset(None).goal;
    assert_ne!(a[0].1, w.views.view(goal_node), "goal_condition = random: not the reference picture");
}

#[test]
fn held_out_goals_are_never_training_goals_and_are_the_unseen_test_goals() {
    let w = rendered_world(&["env.held_out_goals=0.3"]);
    let held: Vec<usize> = (0..w.map.len()).filter(|&i| w.held_out_goals[i]).collect();
    assert_eq!(held.len(), (0.3 * w.map.len() as f64).round() as usize);
    let mut train = NavEnv::new(w.clone(), settings(), 1);
    let mut test = NavEnv::with_split(w.clone(), settings(), 1, Split::UNSEEN_GOALS);
    for _ in 0..500 {
        assert!(!w.held_out_goals[train.reset(None).goal]);
        assert!(w.held_out_goals[test.reset(None).goal]);
    }
    assert_eq!(test.log().goals.iter().copied().collect::<Vec<_>>(), held, "every held-out goal is tested");
}

#[test]
fn unseen_conditions_come_from_held_out_families_and_seeds_only() {
    let w = rendered_world(&["env.appearance=per_visit", "env.held_out_families=[\"fog\"]"]);
    let mut train = NavEnv::new(w.clone(), settings(), 1);
    let mut test = NavEnv::with_split(w.clone(), settings(), 1, Split::UNSEEN_CONDITIONS);
    for _ in 0..100 {
        train.reset(None);
        test.reset(None);
    }
    assert!(!train.log().families.contains_key("fog") && train.log().families.len() == 5, "{:?}", train.log().families);
    assert_eq!(test.log().families.keys().collect::<Vec<_>>(), vec!["fog", "reference"], "reference: the goals' pictures");
    assert!(train.log().seeds.unwrap().1 < appearance::UNSEEN_SEEDS.start);
    assert!(test.log().seeds.unwrap().0 >= appearance::UNSEEN_SEEDS.start);
}

#[test]
fn success_can_scale_with_the_shortest_path() {
    assert!(SuccessRule::BelowActions(10).success(9, 2) && !SuccessRule::BelowActions(10).success(10, 2));
    assert!(SuccessRule::ShortestPlus(2).success(5, 3) && !SuccessRule::ShortestPlus(2).success(6, 3));
    let mut env = NavEnv::new(world(LINE), EnvSettings { success: SuccessRule::ShortestPlus(0), ..S }, 0);
    env.reset_to(0, 2);
    assert_eq!(env.shortest(), 2);
    env.step(Action::Straight);
    assert!(env.step(Action::Straight).success, "the shortest route succeeds");
    env.reset_to(1, 2);
    env.step(Action::Right); // 1 -> 0
    env.step(Action::Straight); // 0 -> 1
    let s = env.step(Action::Straight); // 1 -> 2: 3 actions where 1 was enough
    assert!(s.outcome == Outcome::Goal && !s.success);
}
