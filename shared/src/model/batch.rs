//! Network input for a batch of (state, goal) samples: the distinct views once, and per sample
//! the row of its state view and of its goal view. With `dedup` off every sample gets its own
//! copy (the plain path, kept for environments whose views never repeat and for tests).
//! Views arrive already preprocessed ([`super::input`]), so building a batch is a gather.

use std::collections::HashMap;

use tch::{Device, Kind, Tensor};

use super::input::{dequantize, InputShape};

/// One sample's view as the builder takes it.
#[derive(Clone, Copy)]
enum Input<'a> {
    /// Network input values.
    Values(&'a [f32]),
    /// A pooled view (grey levels), as the replay stores it.
    Pooled(&'a [u8]),
}

#[derive(Debug)]
pub struct ViewBatch {
    /// `[Us, 1, h, w]` f32 network inputs.
    pub state_views: Tensor,
    /// `[B]` i64 rows of `state_views`.
    pub state_idx: Tensor,
    /// `[Ug, 1, h, w]` f32 network inputs.
    pub goal_views: Tensor,
    /// `[B]` i64 rows of `goal_views`.
    pub goal_idx: Tensor,
}

/// Collects network inputs per sample, keyed by a caller-chosen view key (a view-store id, a
/// node…). It holds the views by reference until [`ViewBatchBuilder::build`], which writes each
/// distinct one once, straight into the batch tensor.
pub struct ViewBatchBuilder<'a> {
    shape: InputShape,
    dedup: bool,
    state: Column<'a>,
    goal: Column<'a>,
}

#[derive(Default)]
struct Column<'a> {
    rows: HashMap<u64, i64>,
    inputs: Vec<Input<'a>>,
    /// The key of each row of `inputs`.
    keys: Vec<u64>,
    idx: Vec<i64>,
}

/// A change to one distinct view's network input as the batch is written: called with the
/// view's key and its values.
pub type RowMap<'m> = &'m mut dyn FnMut(u64, &mut [f32]);

impl<'a> Column<'a> {
    fn push(&mut self, key: u64, input: Input<'a>, dedup: bool) {
        let row = match self.rows.get(&key) {
            Some(&row) if dedup => row,
            _ => {
                let row = self.inputs.len() as i64;
                self.inputs.push(input);
                self.keys.push(key);
                self.rows.insert(key, row);
                row
            }
        };
        self.idx.push(row);
    }

    fn build(self, shape: InputShape, device: Device, mut map: Option<RowMap>) -> (Tensor, Tensor) {
        let (n, h, w) = (self.inputs.len() as i64, shape.net_height() as i64, shape.net_width() as i64);
        let len = shape.input_len();
        let views = Tensor::empty([n, 1, h, w], (Kind::Float, Device::Cpu));
        if n > 0 {
            // SAFETY: a fresh contiguous CPU f32 tensor of n * len values (n > 0, so its
            // pointer is not null), not yet shared with anything.
            let out = unsafe { std::slice::from_raw_parts_mut(views.data_ptr() as *mut f32, n as usize * len) };
            for ((row, input), &key) in out.chunks_exact_mut(len).zip(&self.inputs).zip(&self.keys) {
                match *input {
                    Input::Values(x) => row.copy_from_slice(x),
                    Input::Pooled(q) => row.iter_mut().zip(q).for_each(|(o, &v)| *o = dequantize(v)),
                }
                if let Some(f) = map.as_mut() {
                    f(key, row);
                }
            }
        }
        (views.to_device(device), Tensor::from_slice(&self.idx).to_device(device))
    }
}

impl<'a> ViewBatchBuilder<'a> {
    pub fn new(shape: InputShape, dedup: bool) -> Self {
        ViewBatchBuilder { shape, dedup, state: Column::default(), goal: Column::default() }
    }

    /// Adds one sample (network inputs of `shape`); equal keys must mean equal inputs.
    pub fn push(&mut self, state_key: u64, state: &'a [f32], goal_key: u64, goal: &'a [f32]) {
        assert_eq!((state.len(), goal.len()), (self.shape.input_len(), self.shape.input_len()), "network inputs of the builder's shape");
        self.state.push(state_key, Input::Values(state), self.dedup);
        self.goal.push(goal_key, Input::Values(goal), self.dedup);
    }

    /// Adds one sample given as pooled views ([`crate::viewstore::ViewStore::pooled`]).
    pub fn push_pooled(&mut self, state_key: u64, state: &'a [u8], goal_key: u64, goal: &'a [u8]) {
        assert_eq!((state.len(), goal.len()), (self.shape.input_len(), self.shape.input_len()), "pooled views of the builder's shape");
        self.state.push(state_key, Input::Pooled(state), self.dedup);
        self.goal.push(goal_key, Input::Pooled(goal), self.dedup);
    }

    pub fn len(&self) -> usize {
        self.state.idx.len()
    }

    pub fn is_empty(&self) -> bool {
        self.state.idx.is_empty()
    }

    pub fn build(self, device: Device) -> ViewBatch {
        self.build_mapped(device, None, None)
    }

    /// [`ViewBatchBuilder::build`], each distinct state and goal view changed by its map (in
    /// row order, the order of the views' first samples) before it reaches the tensor.
    pub fn build_mapped(self, device: Device, state: Option<RowMap>, goal: Option<RowMap>) -> ViewBatch {
        let (state_views, state_idx) = self.state.build(self.shape, device, state);
        let (goal_views, goal_idx) = self.goal.build(self.shape, device, goal);
        ViewBatch { state_views, state_idx, goal_views, goal_idx }
    }
}
