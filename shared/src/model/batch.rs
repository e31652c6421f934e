//! Network input for a batch of (state, goal) samples: the distinct views once, and per sample
//! the row of its state view and of its goal view. With `dedup` off every sample gets its own
//! copy (the plain path, kept for environments whose views never repeat and for tests).

use std::collections::HashMap;

use tch::{Device, Tensor};

#[derive(Debug)]
pub struct ViewBatch {
    /// `[Us, 1, H, W]` u8.
    pub state_views: Tensor,
    /// `[B]` i64 rows of `state_views`.
    pub state_idx: Tensor,
    /// `[Ug, 1, H, W]` u8.
    pub goal_views: Tensor,
    /// `[B]` i64 rows of `goal_views`.
    pub goal_idx: Tensor,
}

/// Collects pixels per sample, keyed by a caller-chosen view key (a view-store id, a node…).
pub struct ViewBatchBuilder {
    height: i64,
    width: i64,
    dedup: bool,
    state: Column,
    goal: Column,
}

#[derive(Default)]
struct Column {
    rows: HashMap<u64, i64>,
    pixels: Vec<u8>,
    idx: Vec<i64>,
    n_rows: i64,
}

impl Column {
    fn push(&mut self, key: u64, pixels: &[u8], dedup: bool) {
        let row = match self.rows.get(&key) {
            Some(&row) if dedup => row,
            _ => {
                self.pixels.extend_from_slice(pixels);
                self.rows.insert(key, self.n_rows);
                self.n_rows += 1;
                self.n_rows - 1
            }
        };
        self.idx.push(row);
    }

    fn build(self, h: i64, w: i64, device: Device) -> (Tensor, Tensor) {
        let n = self.n_rows;
        let views = Tensor::from_slice(&self.pixels).view([n, 1, h, w]).to_device(device);
        (views, Tensor::from_slice(&self.idx).to_device(device))
    }
}

impl ViewBatchBuilder {
    pub fn new(height: u32, width: u32, dedup: bool) -> Self {
        ViewBatchBuilder { height: height as i64, width: width as i64, dedup, state: Column::default(), goal: Column::default() }
    }

    /// Adds one sample; equal keys must mean equal pixels.
    pub fn push(&mut self, state_key: u64, state: &[u8], goal_key: u64, goal: &[u8]) {
        debug_assert_eq!(state.len() as i64, self.height * self.width);
        self.state.push(state_key, state, self.dedup);
        self.goal.push(goal_key, goal, self.dedup);
    }

    pub fn len(&self) -> usize {
        self.state.idx.len()
    }

    pub fn is_empty(&self) -> bool {
        self.state.idx.is_empty()
    }

    pub fn build(self, device: Device) -> ViewBatch {
        let (state_views, state_idx) = self.state.build(self.height, self.width, device);
        let (goal_views, goal_idx) = self.goal.build(self.height, self.width, device);
        ViewBatch { state_views, state_idx, goal_views, goal_idx }
    }
}
