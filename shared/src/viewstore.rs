//! Distinct views stored once, found by content hash. A topological map shows only a few
//! distinct images while a replay buffer holds hundreds of thousands of steps: steps keep a
//! `u32` view id, and the pixels live here once, reference-counted so memory stays bounded
//! by what the live trajectories use. Each view's network input ([`crate::model::input`]) is
//! computed once, when the view is first stored.

use std::collections::HashMap;

use crate::model::input::{preprocess, InputShape};

/// Pixel storage with content-addressed ids.
#[derive(Debug, Clone)]
pub struct ViewStore {
    shape: InputShape,
    pixels_per_view: usize,
    data: Vec<u8>,
    /// The network input of each slot, `shape.input_len()` values per slot.
    inputs: Vec<f32>,
    refs: Vec<u32>,
    free: Vec<u32>,
    by_hash: HashMap<u64, Vec<u32>>,
}

impl ViewStore {
    pub fn new(shape: InputShape) -> Self {
        ViewStore { shape, pixels_per_view: shape.pixels(), data: Vec::new(), inputs: Vec::new(), refs: Vec::new(), free: Vec::new(), by_hash: HashMap::new() }
    }

    pub fn shape(&self) -> InputShape {
        self.shape
    }

    pub fn pixels_per_view(&self) -> usize {
        self.pixels_per_view
    }

    /// Returns the id of these pixels, storing them if new, and adds one reference.
    pub fn intern(&mut self, pixels: &[u8]) -> u32 {
        assert_eq!(pixels.len(), self.pixels_per_view, "view size differs from the store's");
        let h = xxhash_rust::xxh3::xxh3_64(pixels);
        if let Some(ids) = self.by_hash.get(&h) {
            // Compare bytes too: a hash collision must not merge two different views.
            if let Some(&id) = ids.iter().find(|&&id| self.get(id) == pixels) {
                self.refs[id as usize] += 1;
                return id;
            }
        }
        let id = match self.free.pop() {
            Some(id) => {
                let n = self.pixels_per_view;
                self.data[id as usize * n..(id as usize + 1) * n].copy_from_slice(pixels);
                id
            }
            None => {
                self.data.extend_from_slice(pixels);
                self.inputs.resize(self.inputs.len() + self.shape.input_len(), 0.0);
                self.refs.push(0);
                (self.refs.len() - 1) as u32
            }
        };
        let m = self.shape.input_len();
        preprocess(self.shape, pixels, &mut self.inputs[id as usize * m..(id as usize + 1) * m]);
        self.refs[id as usize] = 1;
        self.by_hash.entry(h).or_default().push(id);
        id
    }

    /// Drops one reference; the slot is reused once none are left.
    pub fn release(&mut self, id: u32) {
        let r = &mut self.refs[id as usize];
        assert!(*r > 0, "release of view {id} without a reference");
        *r -= 1;
        if *r == 0 {
            let h = xxhash_rust::xxh3::xxh3_64(self.get(id));
            if let Some(ids) = self.by_hash.get_mut(&h) {
                ids.retain(|&x| x != id);
                if ids.is_empty() {
                    self.by_hash.remove(&h);
                }
            }
            self.free.push(id);
        }
    }

    pub fn get(&self, id: u32) -> &[u8] {
        let n = self.pixels_per_view;
        &self.data[id as usize * n..(id as usize + 1) * n]
    }

    /// The network input of view `id`.
    pub fn input(&self, id: u32) -> &[f32] {
        let m = self.shape.input_len();
        &self.inputs[id as usize * m..(id as usize + 1) * m]
    }

    /// Views with at least one reference.
    pub fn live(&self) -> usize {
        self.refs.len() - self.free.len()
    }

    /// Bytes of pixel and input storage held (including freed slots awaiting reuse).
    pub fn bytes(&self) -> usize {
        self.data.len() + self.inputs.len() * std::mem::size_of::<f32>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_pixels_share_an_id_and_slots_are_reused() {
        let mut s = ViewStore::new(InputShape::new(1, 3, 1));
        let a = s.intern(&[1, 2, 3]);
        let b = s.intern(&[4, 5, 6]);
        assert_ne!(a, b);
        assert_eq!(s.intern(&[1, 2, 3]), a);
        assert_eq!((s.live(), s.bytes()), (2, 6 + 6 * 4));
        assert_eq!(s.input(b), &[4.0 / 255.0, 5.0 / 255.0, 6.0 / 255.0]);
        s.release(a);
        assert_eq!(s.live(), 2, "a still has one reference");
        s.release(a);
        assert_eq!(s.live(), 1);
        let c = s.intern(&[7, 8, 9]);
        assert_eq!(c, a, "the freed slot is reused");
        assert_eq!(s.get(c), &[7, 8, 9]);
        assert_eq!(s.input(c), &[7.0 / 255.0, 8.0 / 255.0, 9.0 / 255.0], "the reused slot's input is recomputed");
        assert_eq!(s.bytes(), 6 + 6 * 4, "no growth when a slot is free");
        assert_ne!(s.intern(&[1, 2, 3]), b);
    }
}
