//! Multiply-accumulates of one forward pass, counted from the layer shapes, so the benchmark
//! can state a training update's achieved FLOP/s. Element-wise work (ReLU, fusion, softmax)
//! is left out: it is a rounding error next to the convolutions and the linear layers.

use crate::config::{Fusion, ModelConfig};
use crate::map::NUM_ACTIONS;

/// One conv layer's shape on one view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvLayer {
    pub in_channels: u64,
    pub out_channels: u64,
    pub kernel: u64,
    pub stride: u64,
    /// Input height and width.
    pub input: (u64, u64),
    /// Output height and width.
    pub output: (u64, u64),
}

impl ConvLayer {
    /// Multiply-accumulates of its forward pass on one view.
    pub fn macs(&self) -> u64 {
        self.output.0 * self.output.1 * self.out_channels * self.in_channels * self.kernel * self.kernel
    }
}

/// The encoder's conv layers on a `height x width` view (before downsampling), or `None` when
/// the stack does not fit it: a kernel larger than its layer's input, or a zero downsampling,
/// kernel or stride. Config validation refuses such a stack with this.
pub fn checked_conv_layers(cfg: &ModelConfig, height: u32, width: u32) -> Option<Vec<ConvLayer>> {
    if cfg.downsample == 0 {
        return None;
    }
    let (mut h, mut w) = ((height / cfg.downsample) as u64, (width / cfg.downsample) as u64);
    let mut cin = 1u64;
    let mut layers = Vec::new();
    for ((&c, &k), &s) in cfg.conv_channels.iter().zip(&cfg.conv_kernels).zip(&cfg.conv_strides) {
        let (k, s, c) = (u64::try_from(k).ok()?, u64::try_from(s).ok()?, u64::try_from(c).ok()?);
        if k == 0 || s == 0 || k > h || k > w {
            return None;
        }
        let output = ((h - k) / s + 1, (w - k) / s + 1);
        layers.push(ConvLayer { in_channels: cin, out_channels: c, kernel: k, stride: s, input: (h, w), output });
        (h, w) = output;
        cin = c;
    }
    Some(layers)
}

/// The encoder's conv layers of a validated model config ([`checked_conv_layers`]).
pub fn conv_layers(cfg: &ModelConfig, height: u32, width: u32) -> Vec<ConvLayer> {
    checked_conv_layers(cfg, height, width).expect("validated model config: the conv stack fits the view")
}

/// MACs of one encoder's conv stack on one view (after downsampling) and of its linear layer.
pub fn encoder_macs(cfg: &ModelConfig, height: u32, width: u32) -> (u64, u64) {
    let layers = conv_layers(cfg, height, width);
    let conv = layers.iter().map(ConvLayer::macs).sum();
    let features = layers.last().map_or(0, |l| l.out_channels * l.output.0 * l.output.1);
    (conv, features * cfg.embedding_size as u64)
}

/// MACs of the fusion and the two heads for one sample.
pub fn head_macs(cfg: &ModelConfig) -> u64 {
    let e = cfg.embedding_size as u64;
    let fused = if cfg.fusion == Fusion::Concat { 2 * e } else { e };
    let h = cfg.hidden_size as u64;
    let film = if cfg.fusion == Fusion::Film { 2 * e * e } else { 0 };
    film + 2 * (fused * h + h * NUM_ACTIONS as u64)
}

/// FLOPs (2 per MAC) of one forward pass over `state_views` and `goal_views` distinct views and
/// `rows` samples.
pub fn forward_flops(cfg: &ModelConfig, height: u32, width: u32, state_views: u64, goal_views: u64, rows: u64) -> u64 {
    let (conv, fc) = encoder_macs(cfg, height, width);
    let gated_map = cfg.fusion == Fusion::GatedAttention && cfg.gate_on_feature_map;
    // Gating the feature map per sample moves the state embedding after the gather.
    let state_fc = if gated_map { rows * fc } else { state_views * fc };
    let gate = if gated_map { rows * cfg.embedding_size as u64 * *cfg.conv_channels.last().unwrap_or(&0) as u64 } else { 0 };
    2 * (conv * (state_views + goal_views) + fc * goal_views + state_fc + gate + head_macs(cfg) * rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn counts_by_hand() {
        let mut m = Config::default_config().model;
        m.fusion = Fusion::Concat;
        m.downsample = 2;
        m.conv_channels = vec![4, 8];
        m.conv_kernels = vec![4, 3];
        m.conv_strides = vec![2, 1];
        m.embedding_size = 16;
        m.hidden_size = 10;
        // 24x32 view -> 12x16; conv 4x4/2 -> 5x7x4: 5*7*4*1*16 = 2240; conv 3x3/1 -> 3x5x8:
        // 3*5*8*4*9 = 4320. fc: 8*3*5 = 120 inputs -> 16: 1920.
        assert_eq!(encoder_macs(&m, 24, 32), (2240 + 4320, 1920));
        let l = conv_layers(&m, 24, 32);
        assert_eq!(l[1], ConvLayer { in_channels: 4, out_channels: 8, kernel: 3, stride: 1, input: (5, 7), output: (3, 5) });
        assert_eq!((l[0].input, l[0].macs()), ((12, 16), 2240));
        // concat: 32 -> 10 -> 3, twice: 2 * (320 + 30) = 700.
        assert_eq!(head_macs(&m), 700);
        assert_eq!(forward_flops(&m, 24, 32, 2, 3, 7), 2 * (6560 * 5 + 1920 * 5 + 700 * 7));
    }
}
