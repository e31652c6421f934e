//! An environment copy's state in a checkpoint: its random stream at its exact position, the
//! episode it is in (node, goal, the goal's and the last observation's pictures, the step
//! count) and what it has drawn, so that a restored copy steps on exactly as the saved one
//! would have, rendered pictures included.

use std::sync::Arc;

use super::{DrawLog, NavEnv, Shown};
use crate::snapshot::{Reader, SnapshotError, Writer};

impl NavEnv {
    /// Writes everything about this copy that stepping changes.
    pub fn save_state(&self, w: &mut Writer) {
        w.rng(&self.rng);
        w.u64(self.node as u64);
        w.u64(self.goal as u64);
        w.u32(self.shortest);
        save_shown(w, &self.goal_shown);
        save_shown(w, &self.shown);
        w.u32(self.steps);
        w.bool(self.done);
        let log = &self.log;
        w.u64(log.families.len() as u64);
        for (name, n) in &log.families {
            w.str(name);
            w.u64(*n);
        }
        w.bool(log.seeds.is_some());
        let (lo, hi) = log.seeds.unwrap_or_default();
        w.u64(lo);
        w.u64(hi);
        w.u64(log.goals.len() as u64);
        for &g in &log.goals {
            w.u64(g as u64);
        }
    }

    /// Restores what [`save_state`](Self::save_state) wrote, checking it against this copy's
    /// world; on an error the copy is unchanged.
    pub fn load_state(&mut self, r: &mut Reader) -> Result<(), SnapshotError> {
        let nodes = self.world.map.len();
        let node_index = |r: &mut Reader, field: &str| -> Result<usize, SnapshotError> {
            let n = r.u64(field)?;
            usize::try_from(n).ok().filter(|&n| n < nodes).ok_or_else(|| Reader::mismatch(field, format!("node {n}, but the map has {nodes} nodes (another map?)")))
        };
        let rng = r.rng("environment random stream")?;
        let node = node_index(r, "environment node")?;
        let goal = node_index(r, "environment goal")?;
        let shortest = r.u32("environment shortest path")?;
        let goal_shown = self.load_shown(r, "environment goal picture")?;
        let shown = self.load_shown(r, "environment picture")?;
        let steps = r.u32("environment steps")?;
        let done = r.bool("environment episode ended")?;
        let mut log = DrawLog::default();
        for _ in 0..r.len("drawn families")? {
            let name = r.str("drawn family name")?;
            log.families.insert(name, r.u64("drawn family count")?);
        }
        let has_seeds = r.bool("drawn seeds")?;
        let seeds = (r.u64("drawn seed min")?, r.u64("drawn seed max")?);
        log.seeds = has_seeds.then_some(seeds);
        for _ in 0..r.len("drawn goals")? {
            log.goals.insert(node_index(r, "drawn goal")?);
        }
        (self.rng, self.node, self.goal, self.shortest, self.goal_shown, self.shown, self.steps, self.done, self.log) =
            (rng, node, goal, shortest, goal_shown, shown, steps, done, log);
        Ok(())
    }

    fn load_shown(&self, r: &mut Reader, field: &str) -> Result<Shown, SnapshotError> {
        match r.u8(field)? {
            0 => {
                let i = r.u64(field)?;
                let views = self.world.views.len();
                usize::try_from(i).ok().filter(|&i| i < views).map(Shown::Stored).ok_or_else(|| Reader::mismatch(field, format!("stored view {i}, but the world has {views}")))
            }
            1 => {
                let p = r.bytes(field)?;
                let want = self.world.views.view(0).len();
                if p.len() != want {
                    return Err(Reader::mismatch(field, format!("a picture of {} bytes, but this world's pictures have {want} (another env.image_height/env.image_width?)", p.len())));
                }
                Ok(Shown::Fresh { bytes: Arc::new(p.to_vec()), pooled: 1 })
            }
            2 => {
                let k = r.u32(field)?;
                let p = r.bytes(field)?;
                let pool = self.world.appearance.pool();
                if k != pool {
                    return Err(Reader::mismatch(field, format!("a picture pooled by {k}, but this world draws its pictures pooled by {pool} (another model.downsample?)")));
                }
                let (w, h) = (self.world.views.width / k, self.world.views.height / k);
                if p.len() != (w * h) as usize {
                    return Err(Reader::mismatch(field, format!("a pooled picture of {} bytes, but this world's have {} (another env.image_height/env.image_width?)", p.len(), w * h)));
                }
                Ok(Shown::Fresh { bytes: Arc::new(p.to_vec()), pooled: k })
            }
            x => Err(Reader::mismatch(field, format!("picture kind {x}, expected 0 (stored), 1 (rendered) or 2 (rendered, pooled)"))),
        }
    }
}

fn save_shown(w: &mut Writer, s: &Shown) {
    match s {
        Shown::Stored(i) => {
            w.u8(0);
            w.u64(*i as u64);
        }
        Shown::Fresh { bytes, pooled: 1 } => {
            w.u8(1);
            w.bytes(bytes);
        }
        Shown::Fresh { bytes, pooled } => {
            w.u8(2);
            w.u32(*pooled);
            w.bytes(bytes);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::WorldConfig;
    use crate::env::{EnvSettings, World};
    use crate::map::Action;

    /// What one step showed: node, goal, the two pictures, the reward.
    type Seen = (usize, usize, Vec<u8>, Vec<u8>, f32);

    /// Steps `e` with a fixed action pattern, resetting at episode ends; what it observed.
    fn walk(e: &mut NavEnv, n: usize) -> Vec<Seen> {
        let mut out = Vec::new();
        for i in 0..n {
            let a = Action::from_index(i % 3).unwrap();
            let s = e.step(a);
            out.push((s.obs.node, s.obs.goal, s.obs.state_view().to_vec(), s.obs.goal_view().to_vec(), s.reward));
            if s.terminated || s.truncated {
                e.reset(None);
            }
        }
        out
    }

    /// A world on the rendered example map, 16x43 pictures.
    fn world_of(sets: &[&str]) -> (Arc<World>, EnvSettings) {
        pooled_world_of(sets, 1)
    }

    /// [`world_of`] for pictures seen pooled by `downsample` ([`WorldConfig::for_downsample`]).
    fn pooled_world_of(sets: &[&str], downsample: u32) -> (Arc<World>, EnvSettings) {
        let mut cfg = WorldConfig::default_config();
        let map = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/example/two_blocks_planner.txt");
        cfg.set(&format!("env.map={}", map.display())).unwrap();
        for kv in ["env.image_height=16", "env.image_width=43", "env.max_episode_steps=12"].iter().chain(sets) {
            cfg.set(kv).unwrap();
        }
        let cfg = cfg.for_downsample(downsample);
        (Arc::new(World::from_config(&cfg).unwrap()), EnvSettings::from_config(&cfg))
    }

    #[test]
    fn a_restored_copy_steps_on_exactly_as_the_saved_one_rendered_pictures_included() {
        for sets in [&[][..], &["env.appearance=per_visit", "env.goal_condition=random"][..]] {
            let (world, settings) = world_of(sets);
            let mut a = NavEnv::new(world.clone(), settings, 11);
            a.reset(None);
            walk(&mut a, 7);
            if !sets.is_empty() {
                assert!(matches!(a.current().state, Shown::Fresh { .. }) && matches!(a.current().goal_shown, Shown::Fresh { .. }), "per_visit pictures are rendered");
            }
            let mut w = Writer::new(b"ENVSTATE", 1);
            a.save_state(&mut w);
            let mut b = NavEnv::new(world.clone(), settings, 999);
            let mut r = Reader::open(&w.bytes, b"ENVSTATE", 1).unwrap();
            b.load_state(&mut r).unwrap();
            r.finish().unwrap();
            let (oa, ob) = (a.current(), b.current());
            assert_eq!((oa.node, oa.goal, oa.state_view(), oa.goal_view()), (ob.node, ob.goal, ob.state_view(), ob.goal_view()), "{sets:?}");
            assert_eq!(walk(&mut a, 40), walk(&mut b, 40), "{sets:?}: the same steps, pictures and rewards");
            assert_eq!(a.log(), b.log());
        }
    }

    #[test]
    fn a_state_of_another_world_is_refused_by_field() {
        let (world, settings) = world_of(&["env.appearance=per_visit", "env.goal_condition=random"]);
        let mut a = NavEnv::new(world, settings, 1);
        a.reset(None);
        let mut w = Writer::new(b"ENVSTATE", 1);
        a.save_state(&mut w);
        let (other, settings) = world_of(&["env.appearance=per_visit", "env.image_height=32", "env.image_width=86"]);
        let mut b = NavEnv::new(other, settings, 1);
        let err = b.load_state(&mut Reader::open(&w.bytes, b"ENVSTATE", 1).unwrap()).unwrap_err().to_string();
        assert!(err.starts_with("environment goal picture: a picture of") && err.contains("env.image_height"), "{err}");
    }

    #[test]
    fn a_pooling_worlds_pictures_are_saved_pooled_and_restored_only_into_a_world_pooling_alike() {
        let sets = ["env.appearance=per_visit", "env.goal_condition=random"];
        let (world, settings) = pooled_world_of(&sets, 2);
        let mut a = NavEnv::new(world.clone(), settings, 5);
        a.reset(None);
        walk(&mut a, 5);
        assert!(matches!(a.current().state, Shown::Fresh { pooled: 2, .. }), "{:?}", a.current().state);
        assert_eq!(a.current().state_view().len(), (16 / 2) * (43 / 2));
        let mut w = Writer::new(b"ENVSTATE", 1);
        a.save_state(&mut w);
        let mut b = NavEnv::new(world, settings, 77);
        b.load_state(&mut Reader::open(&w.bytes, b"ENVSTATE", 1).unwrap()).unwrap();
        assert_eq!(walk(&mut a, 30), walk(&mut b, 30), "the same steps, pooled pictures and rewards");
        let (other, settings) = pooled_world_of(&sets, 4);
        let mut c = NavEnv::new(other, settings, 1);
        let err = c.load_state(&mut Reader::open(&w.bytes, b"ENVSTATE", 1).unwrap()).unwrap_err().to_string();
        assert!(err.contains("pooled by 2, but this world draws its pictures pooled by 4"), "{err}");
    }
}
