//! The same-place objective: InfoNCE (CURL, Laskin et al. 2020; SimCLR's cosine form) between
//! the goal stream's embeddings of one node rendered under two training conditions, every
//! other node of the batch a negative. It asks the goal encoder for what a place is, not for
//! what light it was photographed in.
//!
//! The pictures are the world's stored training variants of training goals only: held-out
//! conditions and held-out goals never enter it, so it cannot leak the tests.

use rand::seq::index::sample;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

use navrl::env::World;

/// `mean_i −log softmax_j(cos(a_i, b_j) / τ)_i`: anchors `a` and positives `b` are `[N, E]`, row
/// i of each the same place.
pub fn info_nce(anchors: &Tensor, positives: &Tensor, temperature: f64) -> Tensor {
    let unit = |x: &Tensor| x / x.norm_scalaropt_dim(2, [-1], true).clamp_min(1e-8);
    let logits = unit(anchors).matmul(&unit(positives).transpose(0, 1)) / temperature;
    let n = anchors.size()[0];
    let labels = Tensor::arange(n, (Kind::Int64, anchors.device()));
    logits.cross_entropy_for_logits(&labels)
}

/// The stored pictures the objective draws pairs from: per training goal, the indices of its
/// training-condition variants in the world's views.
pub struct PlacePictures {
    /// (node, stored view index of each of its training variants).
    nodes: Vec<(usize, Vec<usize>)>,
}

impl PlacePictures {
    /// The training goals of `world` and their training variants; `None` where fewer than two
    /// nodes or two variants per node are there to pair.
    pub fn of(world: &World) -> Option<PlacePictures> {
        let a = &world.appearance;
        let nodes: Vec<(usize, Vec<usize>)> =
            (0..world.map.len()).filter(|&n| !world.held_out_goals[n]).filter_map(|n| a.training_variants(n).map(|v| (n, v))).filter(|(_, v)| v.len() >= 2).collect();
        (nodes.len() >= 2).then_some(PlacePictures { nodes })
    }

    /// How many places pairs can be drawn from.
    pub fn places(&self) -> usize {
        self.nodes.len()
    }

    /// Up to `n` distinct places, each with two distinct training pictures: (anchor, positive)
    /// stored view indices.
    pub fn draw(&self, n: usize, rng: &mut ChaCha8Rng) -> Vec<(usize, usize)> {
        let n = n.min(self.nodes.len());
        sample(rng, self.nodes.len(), n)
            .into_iter()
            .map(|i| {
                let v = &self.nodes[i].1;
                let a = rng.random_range(0..v.len());
                // A second, different variant: one of the other len − 1.
                let b = (a + 1 + rng.random_range(0..v.len() - 1)) % v.len();
                (v[a], v[b])
            })
            .collect()
    }

    /// The nodes the objective may use, for tests.
    pub fn node_ids(&self) -> Vec<usize> {
        self.nodes.iter().map(|x| x.0).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::acer::losses_tests::vals;

    /// f32 math on 2- and 3-element rows: a few dozen operations on numbers of order 1, so
    /// rounding stays near 1e-6 relative; 1e-5 leaves a margin and still catches a wrong term.
    fn close(got: &[f64], want: &[f64]) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= 1e-5 * w.abs().max(1e-2), "{got:?} vs {want:?}");
        }
    }

    #[test]
    fn pairs_come_from_training_conditions_and_training_goals_only() {
        use rand::SeedableRng;
        let mut cfg = navrl::config::WorldConfig::default_config();
        for kv in ["env.image_height=32", "env.image_width=64", "env.appearance=variants", "env.variants=3", "env.held_out_goals=0.25", "env.held_out_families=[\"fog\"]"] {
            cfg.set(kv).unwrap();
        }
        let world = World::from_config(&cfg).unwrap();
        let p = PlacePictures::of(&world).expect("Town 02 has places to pair");
        let nodes = world.map.len();
        assert!(p.node_ids().iter().all(|&n| !world.held_out_goals[n]), "no held-out goal");
        assert_eq!(p.places(), (0..nodes).filter(|&n| !world.held_out_goals[n]).count());
        // Stored views: [reference: N][training's variants: N*K][the test's: N*K].
        let seen = nodes..nodes + nodes * 3;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for _ in 0..50 {
            let pairs = p.draw(16, &mut rng);
            assert_eq!(pairs.len(), 16);
            let anchors: std::collections::BTreeSet<usize> = pairs.iter().map(|&(a, _)| (a - nodes) / 3).collect();
            assert_eq!(anchors.len(), 16, "distinct places");
            for &(a, b) in &pairs {
                assert!(seen.contains(&a) && seen.contains(&b) && a != b, "two training pictures: {a} {b}");
                assert_eq!((a - nodes) / 3, (b - nodes) / 3, "of one place");
            }
        }
        assert_eq!(p.draw(1000, &mut rng).len(), p.places(), "never more places than there are");
        // A fixed world has no second picture of a place.
        let mut fixed = navrl::config::WorldConfig::default_config();
        fixed.set("env.image_height=32").unwrap();
        fixed.set("env.image_width=64").unwrap();
        assert!(PlacePictures::of(&World::from_config(&fixed).unwrap()).is_none());
    }

    #[test]
    fn two_places_by_hand() {
        // Orthogonal unit embeddings, each place's two views equal; τ = 0.5 makes the logits 2I.
        let a = Tensor::from_slice(&[1.0f32, 0.0, 0.0, 1.0]).view([2, 2]).set_requires_grad(true);
        let b = Tensor::from_slice(&[1.0f32, 0.0, 0.0, 1.0]).view([2, 2]).set_requires_grad(true);
        let loss = info_nce(&a, &b, 0.5);
        // Each row: −log(e² / (e² + 1)) = log(1 + e⁻²).
        let e2 = 2f64.exp();
        close(&[loss.double_value(&[])], &[(1.0 + 1.0 / e2).ln()]);
        loss.backward();
        // ∂L/∂logits = (softmax − onehot) / N; through the cosine at a unit vector x the
        // gradient is projected by (I − x xᵀ), which removes each row's own direction, so only
        // the off-diagonal softmax 1 / (1 + e²) survives, times 1 / (N τ) = 1.
        let s = 1.0 / (1.0 + e2);
        close(&vals(&a.grad()), &[0.0, s, s, 0.0]);
        close(&vals(&b.grad()), &[0.0, s, s, 0.0]);
    }

    #[test]
    fn three_places_against_an_independent_computation() {
        let av = [0.5, -1.0, 2.0, 1.0, 1.0, 0.0, -0.3, 0.2, 0.9];
        let bv = [0.4, -0.8, 2.5, 0.0, 1.0, 0.1, 1.0, 0.3, -0.2];
        let t = 0.2;
        let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let row = |x: &[f64; 9], i: usize| x[3 * i..3 * i + 3].to_vec();
        let mut want = 0.0;
        for i in 0..3 {
            let ai = row(&av, i);
            let logits: Vec<f64> = (0..3).map(|j| {
                let bj = row(&bv, j);
                ai.iter().zip(&bj).map(|(x, y)| x * y).sum::<f64>() / (norm(&ai) * norm(&bj)) / t
            }).collect();
            let lse = logits.iter().map(|l| l.exp()).sum::<f64>().ln();
            want += (lse - logits[i]) / 3.0;
        }
        let f = |x: &[f64; 9]| Tensor::from_slice(&x.map(|v| v as f32)).view([3, 3]);
        close(&[info_nce(&f(&av), &f(&bv), t).double_value(&[])], &[want]);
        // The loss does not depend on the embeddings' lengths, only their directions.
        close(&[info_nce(&(f(&av) * 3.0), &(f(&bv) * 0.5), t).double_value(&[])], &[want]);
    }
}
