//! Network input for a batch of (state, goal) samples: the distinct views once, and per sample
//! the row of its state view and of its goal view. With `dedup` off every sample gets its own
//! copy (the plain path, kept for environments whose views never repeat and for tests).
//! Views arrive already preprocessed ([`super::input`]), so building a batch is a gather.

use std::collections::HashMap;

use tch::{Device, Tensor};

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
/// node…).
pub struct ViewBatchBuilder {
    shape: InputShape,
    dedup: bool,
    state: Column,
    goal: Column,
}

#[derive(Default)]
struct Column {
    rows: HashMap<u64, i64>,
    inputs: Vec<f32>,
    idx: Vec<i64>,
    n_rows: i64,
}

impl Column {
    fn push(&mut self, key: u64, input: Input, dedup: bool) {
        let row = match self.rows.get(&key) {
            Some(&row) if dedup => row,
            _ => {
                match input {
                    Input::Values(x) => self.inputs.extend_from_slice(x),
                    Input::Pooled(q) => self.inputs.extend(q.iter().map(|&v| dequantize(v))),
                }
                self.rows.insert(key, self.n_rows);
                self.n_rows += 1;
                self.n_rows - 1
            }
        };
        self.idx.push(row);
    }

    fn build(self, shape: InputShape, device: Device) -> (Tensor, Tensor) {
        let (n, h, w) = (self.n_rows, shape.net_height() as i64, shape.net_width() as i64);
        let views = Tensor::from_slice(&self.inputs).view([n, 1, h, w]).to_device(device);
        (views, Tensor::from_slice(&self.idx).to_device(device))
    }
}

impl ViewBatchBuilder {
    pub fn new(shape: InputShape, dedup: bool) -> Self {
        ViewBatchBuilder { shape, dedup, state: Column::default(), goal: Column::default() }
    }

    /// Adds one sample (network inputs of `shape`); equal keys must mean equal inputs.
    pub fn push(&mut self, state_key: u64, state: &[f32], goal_key: u64, goal: &[f32]) {
        debug_assert_eq!(state.len(), self.shape.input_len());
        debug_assert_eq!(goal.len(), self.shape.input_len());
        self.state.push(state_key, Input::Values(state), self.dedup);
        self.goal.push(goal_key, Input::Values(goal), self.dedup);
    }

    /// Adds one sample given as pooled views ([`crate::viewstore::ViewStore::pooled`]).
    pub fn push_pooled(&mut self, state_key: u64, state: &[u8], goal_key: u64, goal: &[u8]) {
        debug_assert_eq!(state.len(), self.shape.input_len());
        debug_assert_eq!(goal.len(), self.shape.input_len());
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
        let (state_views, state_idx) = self.state.build(self.shape, device);
        let (goal_views, goal_idx) = self.goal.build(self.shape, device);
        ViewBatch { state_views, state_idx, goal_views, goal_idx }
    }
}
