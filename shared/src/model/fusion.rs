//! Fusion of the state and goal streams. The math is in free functions so it can be tested on
//! known inputs.

use tch::nn::{self, Module};
use tch::Tensor;

use crate::config::{Fusion, ModelConfig};

/// `[s, g]`.
pub fn concat(s: &Tensor, g: &Tensor) -> Tensor {
    Tensor::cat(&[s, g], 1)
}

/// `s ⊙ g`.
pub fn hadamard(s: &Tensor, g: &Tensor) -> Tensor {
    s * g
}

/// Gated-Attention, `s ⊙ sigmoid(g)` (the paper's Eq. 7).
pub fn gated_attention(s: &Tensor, g: &Tensor) -> Tensor {
    s * g.sigmoid()
}

/// FiLM, `γ ⊙ s + β`.
pub fn film(s: &Tensor, gamma: &Tensor, beta: &Tensor) -> Tensor {
    gamma * s + beta
}

/// Per-channel Gated-Attention on a feature map (Chaplot et al.): `x[n,c,·,·] · sigmoid(gate[n,c])`.
pub fn gate_channels(features: &Tensor, gate: &Tensor) -> Tensor {
    let (n, c) = (gate.size()[0], gate.size()[1]);
    features * gate.sigmoid().view([n, c, 1, 1])
}

#[derive(Debug)]
pub struct FusionLayer {
    kind: Fusion,
    /// FiLM's γ and β from the goal embedding.
    film: Option<(nn::Linear, nn::Linear)>,
    /// Goal embedding to one gate per conv channel, for the feature-map variant.
    channel_gate: Option<nn::Linear>,
}

impl FusionLayer {
    pub fn new(p: &nn::Path, cfg: &ModelConfig, channels: i64) -> FusionLayer {
        let e = cfg.embedding_size;
        let film = (cfg.fusion == Fusion::Film)
            .then(|| (nn::linear(p / "film_gamma", e, e, Default::default()), nn::linear(p / "film_beta", e, e, Default::default())));
        let channel_gate = (cfg.fusion == Fusion::GatedAttention && cfg.gate_on_feature_map)
            .then(|| nn::linear(p / "channel_gate", e, channels, Default::default()));
        FusionLayer { kind: cfg.fusion, film, channel_gate }
    }

    pub fn gates_feature_map(&self) -> bool {
        self.channel_gate.is_some()
    }

    pub fn gate_features(&self, state_features: &Tensor, goal_emb: &Tensor) -> Tensor {
        let gate = self.channel_gate.as_ref().expect("only called when gates_feature_map()").forward(goal_emb);
        gate_channels(state_features, &gate)
    }

    pub fn fuse(&self, s: &Tensor, g: &Tensor) -> Tensor {
        match self.kind {
            Fusion::Concat => concat(s, g),
            Fusion::Hadamard => hadamard(s, g),
            Fusion::GatedAttention => gated_attention(s, g),
            Fusion::Film => {
                let (gamma, beta) = self.film.as_ref().expect("built for film");
                // γ = 1 + linear(g), so an untrained FiLM starts as the identity on the state.
                film(s, &(gamma.forward(g) + 1.0), &beta.forward(g))
            }
        }
    }
}
