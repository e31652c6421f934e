use super::*;
use crate::config::WorldConfig;
use crate::env::EnvSettings;

fn world(appearance: &str) -> (Arc<World>, EnvSettings) {
    let mut cfg = WorldConfig::default_config();
    cfg.set("env.image_height=32").unwrap();
    cfg.set("env.image_width=80").unwrap();
    cfg.set(&format!("env.appearance={appearance}")).unwrap();
    cfg.set("env.goal_condition=random").unwrap();
    cfg.set("env.max_episode_steps=6").unwrap();
    (Arc::new(World::from_config(&cfg).unwrap()), EnvSettings::from_config(&cfg))
}

struct Out {
    views: Vec<u8>,
    goals: Vec<u8>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    info: Vec<StepInfo>,
}

impl Out {
    fn new(n: usize, k: usize) -> Out {
        Out { views: vec![0; n * k], goals: vec![0; n * k], rewards: vec![0.0; n], terminated: vec![false; n], truncated: vec![false; n], info: vec![StepInfo::default(); n] }
    }
    fn slots(&mut self) -> Slots<'_> {
        Slots { views: &mut self.views, goals: &mut self.goals, rewards: &mut self.rewards, terminated: &mut self.terminated, truncated: &mut self.truncated, info: &mut self.info }
    }
}

/// Copy i of a batch is the single copy seeded the same, restarted after each episode end.
fn batch_matches_single_copies(appearance: &str, downsample: u32, threads: usize) {
    let (w, settings) = world(appearance);
    let n = 5;
    let writer = ObsWriter::new(&w, downsample);
    let k = writer.len();
    let mut b = Batch::new((0..n as u64).map(|i| NavEnv::new(w.clone(), settings, 100 + i)).collect(), writer.clone(), threads);
    let mut singles: Vec<NavEnv> = (0..n as u64).map(|i| NavEnv::new(w.clone(), settings, 100 + i)).collect();
    let mut out = Out::new(n, k);
    let seeds: Vec<Option<u64>> = (0..n as u64).map(|i| (i % 2 == 0).then_some(40 + i)).collect();
    b.reset(&seeds, out.slots());
    let (mut view, mut goal) = (vec![0u8; k], vec![0u8; k]);
    let mut ended = vec![false; n];
    for (i, e) in singles.iter_mut().enumerate() {
        let o = e.reset(seeds[i]);
        writer.write_obs(&o, &mut view, &mut goal);
        assert_eq!(&out.views[i * k..][..k], &view[..], "reset view of copy {i}");
        assert_eq!(&out.goals[i * k..][..k], &goal[..], "reset goal of copy {i}");
        assert_eq!(out.info[i], StepInfo::of_reset(e, &o));
    }
    let (mut resets, mut ends) = (0, 0);
    for t in 0..30usize {
        let actions: Vec<Action> = (0..n).map(|i| Action::ALL[(i * 7 + t * 3 + t / 4) % 3]).collect();
        b.step(&actions, out.slots());
        for (i, e) in singles.iter_mut().enumerate() {
            let (info, reward, term, trunc) = if ended[i] {
                resets += 1;
                let o = e.reset(None);
                writer.write_obs(&o, &mut view, &mut goal);
                (StepInfo::of_reset(e, &o), 0.0, false, false)
            } else {
                let st = e.step(actions[i]);
                writer.write_obs(&st.obs, &mut view, &mut goal);
                (StepInfo::of_step(e, &st), st.reward as f64, st.terminated, st.truncated)
            };
            ended[i] = term || trunc;
            ends += ended[i] as usize;
            assert_eq!(&out.views[i * k..][..k], &view[..], "step {t}, copy {i}");
            assert_eq!(&out.goals[i * k..][..k], &goal[..], "step {t}, copy {i}");
            assert_eq!((out.info[i], out.rewards[i], out.terminated[i], out.truncated[i]), (info, reward, term, trunc), "step {t}, copy {i}");
        }
    }
    assert!(resets > 0 && ends > 0, "the trajectories cross episode ends");
}

#[test]
fn batch_matches_single_copies_fixed_pooled() {
    batch_matches_single_copies("fixed", 4, 1);
    batch_matches_single_copies("fixed", 4, 3);
}

#[test]
fn batch_matches_single_copies_per_visit() {
    batch_matches_single_copies("per_visit", 1, 2);
    batch_matches_single_copies("per_visit", 2, 8);
}

#[test]
fn pooled_stored_views_equal_pooling_the_pixels() {
    let (w, settings) = world("variants");
    let writer = ObsWriter::new(&w, 4);
    let mut e = NavEnv::new(w.clone(), settings, 3);
    let o = e.reset(None);
    let (mut cached, mut pooled) = (vec![0u8; writer.len()], vec![0u8; writer.len()]);
    writer.write(&o.state, o.state_view(), &mut cached);
    pool(writer.shape, o.state_view(), &mut pooled);
    assert!(matches!(o.state, Shown::Stored(_)));
    assert_eq!(cached, pooled);
    assert_eq!(writer.len(), (32 / 4) * (80 / 4));
}

#[test]
fn a_world_drawing_its_pictures_pooled_shows_the_pooled_bytes_of_a_whole_picture_world() {
    // The same resolution both ways: only where pooling happens differs.
    for resolution in ["full", "half"] {
        let mut cfg = WorldConfig::default_config();
        for kv in ["env.image_height=32", "env.image_width=80", "env.appearance=per_visit", "env.goal_condition=random", "env.max_episode_steps=6"] {
            cfg.set(kv).unwrap();
        }
        cfg.set(&format!("render.resolution={resolution}")).unwrap();
        let whole = Arc::new(World::from_config(&cfg).unwrap());
        let pooling = Arc::new(World::from_config(&cfg.clone().for_downsample(4)).unwrap());
        let settings = EnvSettings::from_config(&cfg);
        let (wa, wb) = (ObsWriter::new(&whole, 4), ObsWriter::new(&pooling, 4));
        let (mut a, mut b) = (NavEnv::new(whole, settings, 21), NavEnv::new(pooling, settings, 21));
        let (mut oa, mut ob) = (a.reset(None), b.reset(None));
        let mut fresh = 0;
        for i in 0..40 {
            let (mut va, mut ga, mut vb, mut gb) = (vec![0u8; wa.len()], vec![0u8; wa.len()], vec![1u8; wb.len()], vec![1u8; wb.len()]);
            wa.write_obs(&oa, &mut va, &mut ga);
            wb.write_obs(&ob, &mut vb, &mut gb);
            assert_eq!((va, ga), (vb, gb), "{resolution}: step {i}");
            if let Shown::Fresh { bytes, pooled } = &ob.state {
                assert_eq!((*pooled, bytes.len()), (4, wb.len()), "only the pooled picture is drawn");
                assert!(matches!(oa.state, Shown::Fresh { pooled: 1, .. }));
                fresh += 1;
            }
            let action = Action::from_index(i % 3).unwrap();
            let (sa, sb) = (a.step(action), b.step(action));
            assert_eq!((sa.reward, sa.terminated, sa.truncated), (sb.reward, sb.terminated, sb.truncated));
            (oa, ob) = if sa.terminated || sa.truncated { (a.reset(None), b.reset(None)) } else { (sa.obs, sb.obs) };
        }
        assert!(fresh > 20, "{resolution}: {fresh} fresh pictures");
    }
}
