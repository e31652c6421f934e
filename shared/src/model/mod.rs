//! The universal value function approximator: two identical CNN streams (current view, goal
//! view), a fusion of their embeddings, and an actor-critic head giving Q(s,g,·) and π(·|s,g).
//!
//! Inputs come as a [`ViewBatch`]: the distinct views of a batch once, plus an index per sample,
//! so the CNNs run once per distinct view and the embeddings are gathered back per sample.

pub mod batch;
pub mod encoder;
pub mod fusion;
pub mod input;
pub mod weights;

use tch::nn::{self, Module};
use tch::{Device, Tensor};

use crate::config::{Fusion, ModelConfig};
pub use batch::{ViewBatch, ViewBatchBuilder};
pub use input::{InputShape, NodeInputs};
use encoder::Encoder;
use fusion::FusionLayer;

/// What the network gives for a batch of (state, goal) samples.
#[derive(Debug)]
pub struct Output {
    /// Policy logits, `[B, 3]`.
    pub logits: Tensor,
    /// Action values Q(s, g, ·), `[B, 3]`.
    pub q: Tensor,
}

impl Output {
    pub fn probs(&self) -> Tensor {
        self.logits.softmax(-1, tch::Kind::Float)
    }
}

/// The network, its variables in a caller-owned [`nn::VarStore`].
#[derive(Debug)]
pub struct Network {
    state_encoder: Encoder,
    /// `None` when `share_encoder` is set: the goal view goes through the state encoder.
    goal_encoder: Option<Encoder>,
    fusion: FusionLayer,
    q1: nn::Linear,
    q2: nn::Linear,
    pi1: nn::Linear,
    pi2: nn::Linear,
    shape: InputShape,
}

impl Network {
    /// Builds the layers under `vs`; input views are `height x width`.
    pub fn new(vs: &nn::Path, cfg: &ModelConfig, height: u32, width: u32) -> Network {
        let state_encoder = Encoder::new(&(vs / "state_encoder"), cfg, height, width);
        let goal_encoder = (!cfg.share_encoder).then(|| Encoder::new(&(vs / "goal_encoder"), cfg, height, width));
        let e = cfg.embedding_size;
        let fusion = FusionLayer::new(&(vs / "fusion"), cfg, state_encoder.feature_channels());
        let fused = if cfg.fusion == Fusion::Concat { 2 * e } else { e };
        let h = cfg.hidden_size;
        Network {
            state_encoder,
            goal_encoder,
            fusion,
            q1: nn::linear(vs / "q1", fused, h, Default::default()),
            q2: nn::linear(vs / "q2", h, crate::map::NUM_ACTIONS as i64, Default::default()),
            pi1: nn::linear(vs / "pi1", fused, h, Default::default()),
            pi2: nn::linear(vs / "pi2", h, crate::map::NUM_ACTIONS as i64, Default::default()),
            shape: InputShape::new(height, width, cfg.downsample),
        }
    }

    /// The views this network takes and the input it makes of them.
    pub fn input_shape(&self) -> InputShape {
        self.shape
    }

    pub fn forward(&self, batch: &ViewBatch) -> Output {
        let goal_enc = self.goal_encoder.as_ref().unwrap_or(&self.state_encoder);
        let state_features = self.state_encoder.features(&batch.state_views);
        let goal_emb = goal_enc.embed(&goal_enc.features(&batch.goal_views)).index_select(0, &batch.goal_idx);
        let fused = if self.fusion.gates_feature_map() {
            let gated = self.fusion.gate_features(&state_features.index_select(0, &batch.state_idx), &goal_emb);
            self.state_encoder.embed(&gated)
        } else {
            let state_emb = self.state_encoder.embed(&state_features).index_select(0, &batch.state_idx);
            self.fusion.fuse(&state_emb, &goal_emb)
        };
        let q = self.q2.forward(&self.q1.forward(&fused).relu());
        let logits = self.pi2.forward(&self.pi1.forward(&fused).relu());
        Output { logits, q }
    }
}

/// A network with its own variable store on `device`.
pub struct Model {
    pub vs: nn::VarStore,
    pub net: Network,
}

impl Model {
    pub fn new(cfg: &ModelConfig, height: u32, width: u32, device: Device) -> Model {
        let vs = nn::VarStore::new(device);
        let net = Network::new(&vs.root(), cfg, height, width);
        Model { vs, net }
    }
}

#[cfg(test)]
mod tests;
