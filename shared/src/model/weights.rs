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
    let mut out = vec![0.0; flat_len(vs)];
    write_flat(vs, &mut out).expect("sized by flat_len");
    out
}

/// Whether a variable can be copied through a plain slice: a contiguous f32 CPU tensor (every
/// variable of a CPU network). That is one pass instead of a staging tensor and a second copy.
fn plain(t: &Tensor) -> bool {
    t.device() == tch::Device::Cpu && t.kind() == Kind::Float && t.is_contiguous()
}

/// A plain variable's values.
fn cpu_values(t: &Tensor) -> Option<&[f32]> {
    // SAFETY: a contiguous f32 CPU tensor holds numel() f32 values at data_ptr(), and they live
    // as long as the borrowed tensor.
    plain(t).then(|| unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, t.numel()) })
}

/// A plain variable's values, to overwrite.
fn cpu_values_mut(t: &mut Tensor) -> Option<&mut [f32]> {
    // SAFETY: as in `cpu_values`; the exclusive borrow of the handle stands for the storage,
    // which no other thread uses while the variables are loaded.
    plain(t).then(|| unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) })
}

/// [`to_flat`] into a caller's buffer of exactly [`flat_len`] values (a loaned shared-memory
/// sample: the weights are written once, in place).
pub fn write_flat(vs: &VarStore, out: &mut [f32]) -> Result<(), FlatError> {
    let want = flat_len(vs);
    if out.len() != want {
        return Err(FlatError::Length { got: out.len(), want });
    }
    let mut offset = 0;
    for (_, t) in sorted_vars(vs) {
        let n = t.numel();
        let dst = &mut out[offset..offset + n];
        match cpu_values(&t) {
            Some(src) => dst.copy_from_slice(src),
            None => t.detach().to_kind(Kind::Float).to_device(tch::Device::Cpu).contiguous().view([-1]).copy_data(dst, n),
        }
        offset += n;
    }
    Ok(())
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
            let src = &flat[offset..offset + n];
            match cpu_values_mut(&mut t) {
                Some(dst) => dst.copy_from_slice(src),
                None => t.copy_(&Tensor::from_slice(src).view(t.size().as_slice()).to_device(t.device())),
            }
            offset += n;
        }
    });
    Ok(())
}

/// Applies `f(dst_var, src_var)` to each pair of same-named variables of two stores of the same
/// network, without gradient tracking.
fn each_pair(dst: &VarStore, src: &VarStore, what: &str, mut f: impl FnMut(&mut Tensor, &Tensor)) {
    let d = sorted_vars(dst);
    let s = sorted_vars(src);
    assert_eq!(d.len(), s.len(), "{what} needs two stores of the same network");
    tch::no_grad(|| {
        for ((nd, mut td), (ns, ts)) in d.into_iter().zip(s) {
            debug_assert_eq!(nd, ns);
            f(&mut td, &ts);
        }
    });
}

/// Copies every variable of `src` into `dst` (same architecture), tensor to tensor.
pub fn copy_vars(dst: &VarStore, src: &VarStore) {
    each_pair(dst, src, "copy_vars", |d, s| d.copy_(s));
}

/// `avg ← α·avg + (1−α)·src`, variable by variable (same architecture).
pub fn ema_update(avg: &VarStore, src: &VarStore, alpha: f64) {
    // One pass without a temporary.
    each_pair(avg, src, "ema_update", |a, s| {
        let _ = a.lerp_(s, 1.0 - alpha);
    });
}
