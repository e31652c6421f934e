//! Distinct views stored once, found by content hash. A topological map shows only a few
//! distinct images while a replay buffer holds hundreds of thousands of steps: steps keep a
//! `u32` view id, and the pixels live here once, reference-counted so memory stays bounded
//! by what the live trajectories use.

use std::collections::HashMap;

/// Pixel storage with content-addressed ids.
#[derive(Debug, Clone)]
pub struct ViewStore {
    pixels_per_view: usize,
    data: Vec<u8>,
    refs: Vec<u32>,
    free: Vec<u32>,
    by_hash: HashMap<u64, Vec<u32>>,
}

impl ViewStore {
    pub fn new(pixels_per_view: usize) -> Self {
        ViewStore { pixels_per_view, data: Vec::new(), refs: Vec::new(), free: Vec::new(), by_hash: HashMap::new() }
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
                self.refs.push(0);
                (self.refs.len() - 1) as u32
            }
        };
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

    /// Views with at least one reference.
    pub fn live(&self) -> usize {
        self.refs.len() - self.free.len()
    }

    /// Bytes of pixel storage held (including freed slots awaiting reuse).
    pub fn bytes(&self) -> usize {
        self.data.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_pixels_share_an_id_and_slots_are_reused() {
        let mut s = ViewStore::new(3);
        let a = s.intern(&[1, 2, 3]);
        let b = s.intern(&[4, 5, 6]);
        assert_ne!(a, b);
        assert_eq!(s.intern(&[1, 2, 3]), a);
        assert_eq!((s.live(), s.bytes()), (2, 6));
        s.release(a);
        assert_eq!(s.live(), 2, "a still has one reference");
        s.release(a);
        assert_eq!(s.live(), 1);
        let c = s.intern(&[7, 8, 9]);
        assert_eq!(c, a, "the freed slot is reused");
        assert_eq!(s.get(c), &[7, 8, 9]);
        assert_eq!(s.bytes(), 6, "no growth when a slot is free");
        assert_ne!(s.intern(&[1, 2, 3]), b);
    }
}
