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
        tch::no_grad(|| {
            let states: Vec<usize> = pairs.iter().map(|p| p.0).collect();
            let goals: Vec<usize> = pairs.iter().map(|p| p.1).collect();
            let s = rows(&mut self.state, &states, inputs, device, |v| net.state_part(v));
            let g = rows(&mut self.goal, &goals, inputs, device, |v| net.goal_part(v));
            net.head(&s, &g).probs()
        })
    }
}

/// The parts of `nodes` stacked in order, computing the missing ones in one batch.
fn rows(cache: &mut [Option<Tensor>], nodes: &[usize], inputs: &NodeInputs, device: Device, part: impl Fn(&Tensor) -> Tensor) -> Tensor {
    let mut missing: Vec<usize> = nodes.iter().copied().filter(|&n| cache[n].is_none()).collect();
    missing.sort_unstable();
    missing.dedup();
    if !missing.is_empty() {
        let shape = inputs.shape();
        let mut data = Vec::with_capacity(missing.len() * shape.input_len());
        for &n in &missing {
            data.extend_from_slice(inputs.get(n));
        }
        let views = Tensor::from_slice(&data).view([missing.len() as i64, 1, shape.net_height() as i64, shape.net_width() as i64]).to_device(device);
        let out = part(&views);
        for (i, &n) in missing.iter().enumerate() {
            cache[n] = Some(out.get(i as i64));
        }
    }
    let parts: Vec<&Tensor> = nodes.iter().map(|&n| cache[n].as_ref().expect("filled above")).collect();
    Tensor::stack(&parts, 0)
}
