//! Weights as one contiguous f32 buffer with a version (what the learner broadcasts), and the
//! exponential moving average that ACER's average policy network needs.

use tch::nn::VarStore;
use tch::{Kind, Tensor};

/// Variables in a stable order (sorted by name), so both sides agree on the flat layout.
fn sorted_vars(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Number of f32 values in the flat buffer.
pub fn flat_len(vs: &VarStore) -> usize {
    sorted_vars(vs).iter().map(|(_, t)| t.numel()).sum()
}

/// Every variable, flattened and concatenated in name order.
pub fn to_flat(vs: &VarStore) -> Vec<f32> {
    let mut out = Vec::with_capacity(flat_len(vs));
    for (_, t) in sorted_vars(vs) {
        let t = t.detach().to_kind(Kind::Float).to_device(tch::Device::Cpu).contiguous().view([-1]);
        let n = t.numel();
        let start = out.len();
        out.resize(start + n, 0.0);
        t.copy_data(&mut out[start..], n);
    }
    out
}

/// Why a flat buffer could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum FlatError {
    /// The buffer does not have one value per network parameter.
    #[error("weight buffer has {got} values, the network has {want}")]
    Length { got: usize, want: usize },
}

/// Copies a flat buffer (from [`to_flat`] of the same architecture) into the variables.
pub fn load_flat(vs: &VarStore, flat: &[f32]) -> Result<(), FlatError> {
    let want = flat_len(vs);
    if flat.len() != want {
        return Err(FlatError::Length { got: flat.len(), want });
    }
    let mut offset = 0;
    tch::no_grad(|| {
        for (_, mut t) in sorted_vars(vs) {
            let n = t.numel();
            let src = Tensor::from_slice(&flat[offset..offset + n]).view(t.size().as_slice()).to_device(t.device());
            t.copy_(&src);
            offset += n;
        }
    });
    Ok(())
}

/// `avg ← α·avg + (1−α)·src`, variable by variable (same architecture).
pub fn ema_update(avg: &VarStore, src: &VarStore, alpha: f64) {
    let a = sorted_vars(avg);
    let s = sorted_vars(src);
    assert_eq!(a.len(), s.len(), "ema_update needs two stores of the same network");
    tch::no_grad(|| {
        for ((na, mut ta), (ns, ts)) in a.into_iter().zip(s) {
            debug_assert_eq!(na, ns);
            // avg <- alpha avg + (1 - alpha) src, in one pass without a temporary.
            let _ = ta.lerp_(&ts, 1.0 - alpha);
        }
    });
}
