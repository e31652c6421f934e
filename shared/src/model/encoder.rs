//! One CNN stream: a conv stack (Nature DQN by default) over the preprocessed view
//! ([`super::input`]: averaged down and scaled), and a linear embedding. The embedding has no activation so that Hadamard and
//! gated fusion can use signed values.

use tch::nn::{self, Module};
use tch::Tensor;

use crate::config::ModelConfig;

#[derive(Debug)]
pub struct Encoder {
    convs: Vec<nn::Conv2D>,
    fc: nn::Linear,
    channels: i64,
}

/// Spatial size after the downsampling and the conv stack.
pub fn feature_size(cfg: &ModelConfig, height: u32, width: u32) -> (i64, i64) {
    let last = super::flops::conv_layers(cfg, height, width).last().map(|l| l.output);
    let (h, w) = last.unwrap_or(((height / cfg.downsample) as u64, (width / cfg.downsample) as u64));
    (h as i64, w as i64)
}

impl Encoder {
    pub fn new(p: &nn::Path, cfg: &ModelConfig, height: u32, width: u32) -> Encoder {
        let mut convs = Vec::new();
        let mut cin = 1;
        for (i, ((&c, &k), &s)) in cfg.conv_channels.iter().zip(&cfg.conv_kernels).zip(&cfg.conv_strides).enumerate() {
            convs.push(nn::conv2d(p / format!("conv{i}"), cin, c, k, nn::ConvConfig { stride: s, ..Default::default() }));
            cin = c;
        }
        let (h, w) = feature_size(cfg, height, width);
        let fc = nn::linear(p / "fc", cin * h * w, cfg.embedding_size, Default::default());
        Encoder { convs, fc, channels: cin }
    }

    pub fn feature_channels(&self) -> i64 {
        self.channels
    }

    /// `[N, 1, h, w]` network inputs to conv features `[N, C, h', w']`.
    pub fn features(&self, inputs: &Tensor) -> Tensor {
        let mut x = inputs.shallow_clone();
        for c in &self.convs {
            x = c.forward(&x).relu();
        }
        x
    }

    /// Conv features to the embedding `[N, E]`.
    pub fn embed(&self, features: &Tensor) -> Tensor {
        self.fc.forward(&features.flatten(1, -1))
    }
}
