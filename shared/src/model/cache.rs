//! Per-view network parts for acting. The state and goal streams see one view each, so what
//! they make of a node's view depends on the weights alone; an actor keeps it per node until the
//! next weights and runs the CNNs only for nodes it has not met under this version. On a
//! topological map (32 views) most steps then cost only the fusion and the head.

use tch::{Device, Tensor};

use super::input::NodeInputs;
use super::Network;

/// Parts per node under the current weights; [`PartCache::clear`] on every weights change.
#[derive(Debug)]
pub struct PartCache {
    state: Vec<Option<Tensor>>,
    goal: Vec<Option<Tensor>>,
}

impl PartCache {
    /// An empty cache for a map of `nodes` views.
    pub fn new(nodes: usize) -> PartCache {
        PartCache { state: (0..nodes).map(|_| None).collect(), goal: (0..nodes).map(|_| None).collect() }
    }

    /// Forgets every part: the weights changed.
    pub fn clear(&mut self) {
        self.state.iter_mut().chain(self.goal.iter_mut()).for_each(|p| *p = None);
    }

    /// π(·|s,g) `[B, 3]` for `(state node, goal node)` pairs, the same values as
    /// `net.forward` on those views.
    pub fn probs(&mut self, net: &Network, inputs: &NodeInputs, pairs: &[(usize, usize)], device: Device) -> Tensor {
        let keyed: Vec<(PartKey, PartKey)> = pairs.iter().map(|&(s, g)| (PartKey::Stored(s), PartKey::Stored(g))).collect();
        self.probs_of(net, inputs, &keyed, device)
    }

    /// π(·|s,g) `[B, 3]` for pairs of stored views (cached) or fresh inputs (computed now,
    /// not kept: a picture rendered for one visit is never seen again).
    pub fn probs_of(&mut self, net: &Network, inputs: &NodeInputs, pairs: &[(PartKey, PartKey)], device: Device) -> Tensor {
        tch::no_grad(|| {
            let states: Vec<PartKey> = pairs.iter().map(|p| p.0).collect();
            let goals: Vec<PartKey> = pairs.iter().map(|p| p.1).collect();
            let s = rows(&mut self.state, &states, inputs, device, |v| net.state_part(v));
            let g = rows(&mut self.goal, &goals, inputs, device, |v| net.goal_part(v));
            net.head(&s, &g).probs()
        })
    }
}

/// A view a part is wanted for.
#[derive(Clone, Copy, Debug)]
pub enum PartKey<'a> {
    /// A stored view (index into the [`NodeInputs`]), whose part is cached.
    Stored(usize),
    /// A fresh view's network input.
    Fresh(&'a [f32]),
}

/// The parts of `keys` stacked in order, computing the missing ones in one batch.
fn rows(cache: &mut [Option<Tensor>], keys: &[PartKey], inputs: &NodeInputs, device: Device, part: impl Fn(&Tensor) -> Tensor) -> Tensor {
    let mut missing: Vec<usize> = keys.iter().filter_map(|k| match k {
        PartKey::Stored(n) if cache[*n].is_none() => Some(*n),
        _ => None,
    }).collect();
    missing.sort_unstable();
    missing.dedup();
    let fresh: Vec<&[f32]> = keys.iter().filter_map(|k| match k {
        PartKey::Fresh(x) => Some(*x),
        PartKey::Stored(_) => None,
    }).collect();
    let total = missing.len() + fresh.len();
    let mut fresh_parts = Vec::with_capacity(fresh.len());
    if total > 0 {
        let shape = inputs.shape();
        let mut data = Vec::with_capacity(total * shape.input_len());
        for &n in &missing {
            data.extend_from_slice(inputs.get(n));
        }
        for x in &fresh {
            data.extend_from_slice(x);
        }
        let views = Tensor::from_slice(&data).view([total as i64, 1, shape.net_height() as i64, shape.net_width() as i64]).to_device(device);
        let out = part(&views);
        for (i, &n) in missing.iter().enumerate() {
            cache[n] = Some(out.get(i as i64));
        }
        fresh_parts.extend((missing.len()..total).map(|i| out.get(i as i64)));
    }
    let mut next_fresh = fresh_parts.iter();
    let parts: Vec<&Tensor> = keys
        .iter()
        .map(|k| match k {
            PartKey::Stored(n) => cache[*n].as_ref().expect("filled above"),
            PartKey::Fresh(_) => next_fresh.next().expect("one part per fresh view"),
        })
        .collect();
    Tensor::stack(&parts, 0)
}
