//! The universal value function approximator: two identical CNN streams (current view, goal
//! view), a fusion of their embeddings, and an actor-critic head giving Q(s,g,·) and π(·|s,g).
//!
//! Inputs come as a [`ViewBatch`]: the distinct views of a batch once, plus an index per sample,
//! so the CNNs run once per distinct view and the embeddings are gathered back per sample.

pub mod batch;
pub mod cache;
pub mod encoder;
pub mod flops;
pub mod fusion;
pub mod input;
pub mod weights;

use tch::nn::{self, Module};
use tch::{Device, Tensor};

use crate::config::{Fusion, ModelConfig};
pub use batch::{ViewBatch, ViewBatchBuilder};
pub use input::{InputShape, NodeInputs, ViewInput};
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
        let state = self.state_part(&batch.state_views).index_select(0, &batch.state_idx);
        let goal = self.goal_part(&batch.goal_views).index_select(0, &batch.goal_idx);
        self.head(&state, &goal)
    }

    /// What the state stream makes of each view, `[U, …]`: its embedding, or its conv feature
    /// map when the goal gates the feature map. It depends on the view alone, so an actor can
    /// keep it per view until the weights change.
    pub fn state_part(&self, views: &Tensor) -> Tensor {
        let features = self.state_encoder.features(views);
        if self.fusion.gates_feature_map() {
            features
        } else {
            self.state_encoder.embed(&features)
        }
    }

    /// The goal stream's embedding of each view, `[U, embedding_size]`.
    pub fn goal_part(&self, views: &Tensor) -> Tensor {
        let goal_enc = self.goal_encoder.as_ref().unwrap_or(&self.state_encoder);
        goal_enc.embed(&goal_enc.features(views))
    }

    /// Fusion and the actor-critic head, on one state part and one goal part per sample.
    pub fn head(&self, state: &Tensor, goal: &Tensor) -> Output {
        let fused = if self.fusion.gates_feature_map() {
            self.state_encoder.embed(&self.fusion.gate_features(state, goal))
        } else {
            self.fusion.fuse(state, goal)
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
