//! Distinct views stored once, found by content hash. A topological map shows only a few
//! distinct images while a replay buffer holds hundreds of thousands of steps: steps keep a
//! `u32` view id, and each distinct view lives here once, reference-counted so memory stays
//! bounded by what the live trajectories use. What is stored is what the network needs: the
//! pooled view ([`crate::model::input::pool`], one byte per network input, 1/16 of the pixels at
//! the default `model.downsample = 4`), made once when the view is first stored. The full pixels
//! are never needed again, which matters where views never repeat (`per_visit`).
//!
//! Views can be *kept*: given a reference that is never released, so that their hashes can
//! be announced to actors, which then send such a view as its hash only
//! ([`acquire`](ViewStore::acquire) finds it again). Only the first `keep` distinct views are
//! kept, so memory stays bounded even when views never repeat.

use std::collections::HashMap;

/// The content hash of a view, as the store and the transport's view slots use it.
pub fn view_hash(pixels: &[u8]) -> u64 {
    xxhash_rust::xxh3::xxh3_64(pixels)
}

use crate::model::input::{pool, InputShape};

/// Pixel storage with content-addressed ids.
#[derive(Debug, Clone)]
pub struct ViewStore {
    shape: InputShape,
    pixels_per_view: usize,
    /// The pooled view of each slot, `shape.input_len()` bytes per slot.
    pooled: Vec<u8>,
    /// Scratch for the pooled view of a view being interned.
    scratch: Vec<u8>,
    refs: Vec<u32>,
    /// Content hash of each slot.
    hashes: Vec<u64>,
    free: Vec<u32>,
    by_hash: HashMap<u64, Vec<u32>>,
    /// Most views to keep; the hashes of those kept, in the order they were kept.
    keep: usize,
    kept: Vec<u64>,
    kept_ids: HashMap<u64, u32>,
    /// Slots stored since the last [`keep_new`](Self::keep_new), while there is room to keep.
    fresh: Vec<u32>,
}

impl ViewStore {
    pub fn new(shape: InputShape) -> Self {
        ViewStore {
            shape,
            pixels_per_view: shape.pixels(),
            pooled: Vec::new(),
            scratch: vec![0; shape.input_len()],
            refs: Vec::new(),
            hashes: Vec::new(),
            free: Vec::new(),
            by_hash: HashMap::new(),
            keep: 0,
            kept: Vec::new(),
            kept_ids: HashMap::new(),
            fresh: Vec::new(),
        }
    }

    /// Keep up to `n` distinct views from now on (see the module doc).
    pub fn set_keep(&mut self, n: usize) {
        self.keep = n;
    }

    /// Keeps the views stored since the last call, while fewer than `keep` are kept. Returns
    /// how many were added: when non-zero, [`kept`](Self::kept) is worth announcing again.
    pub fn keep_new(&mut self) -> usize {
        let before = self.kept.len();
        for id in std::mem::take(&mut self.fresh) {
            let h = self.hashes[id as usize];
            // Skip a slot freed (and maybe reused) meanwhile, a hash already kept, and a hash
            // two different views share: each announced hash must name exactly one view.
            if self.kept.len() >= self.keep || self.refs[id as usize] == 0 || self.kept_ids.contains_key(&h) {
                continue;
            }
            if self.by_hash.get(&h).is_none_or(|ids| ids.len() != 1) {
                continue;
            }
            self.refs[id as usize] += 1;
            self.kept.push(h);
            self.kept_ids.insert(h, id);
        }
        self.kept.len() - before
    }

    /// Hashes of the kept views, in the order they were kept.
    pub fn kept(&self) -> &[u64] {
        &self.kept
    }

    /// Whether the view with content hash `hash` is kept.
    pub fn holds(&self, hash: u64) -> bool {
        self.kept_ids.contains_key(&hash)
    }

    /// Adds one reference to the kept view with content hash `hash`.
    pub fn acquire(&mut self, hash: u64) -> Option<u32> {
        let &id = self.kept_ids.get(&hash)?;
        self.refs[id as usize] += 1;
        Some(id)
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
        let h = view_hash(pixels);
        pool(self.shape, pixels, &mut self.scratch);
        if let Some(ids) = self.by_hash.get(&h) {
            // Compare the stored bytes too: a hash collision must not merge two views the
            // network would see differently.
            if let Some(&id) = ids.iter().find(|&&id| self.pooled(id) == self.scratch.as_slice()) {
                self.refs[id as usize] += 1;
                return id;
            }
        }
        let m = self.shape.input_len();
        let id = match self.free.pop() {
            Some(id) => {
                self.pooled[id as usize * m..(id as usize + 1) * m].copy_from_slice(&self.scratch);
                id
            }
            None => {
                self.pooled.extend_from_slice(&self.scratch);
                self.refs.push(0);
                self.hashes.push(0);
                (self.refs.len() - 1) as u32
            }
        };
        self.hashes[id as usize] = h;
        if self.kept.len() < self.keep {
            self.fresh.push(id);
        }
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
            let h = self.hashes[id as usize];
            if let Some(ids) = self.by_hash.get_mut(&h) {
                ids.retain(|&x| x != id);
                if ids.is_empty() {
                    self.by_hash.remove(&h);
                }
            }
            self.free.push(id);
        }
    }

    /// The pooled view of view `id`: the network input as grey levels
    /// ([`crate::model::input::dequantize`] gives the network's values).
    pub fn pooled(&self, id: u32) -> &[u8] {
        let m = self.shape.input_len();
        &self.pooled[id as usize * m..(id as usize + 1) * m]
    }

    /// Views with at least one reference.
    pub fn live(&self) -> usize {
        self.refs.len() - self.free.len()
    }

    /// Bytes of view storage held (including freed slots awaiting reuse).
    pub fn bytes(&self) -> usize {
        self.pooled.len()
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
        assert_eq!((s.live(), s.bytes()), (2, 6), "a byte per network input");
        assert_eq!(s.pooled(b), &[4, 5, 6]);
        s.release(a);
        assert_eq!(s.live(), 2, "a still has one reference");
        s.release(a);
        assert_eq!(s.live(), 1);
        let c = s.intern(&[7, 8, 9]);
        assert_eq!(c, a, "the freed slot is reused");
        assert_eq!(s.pooled(c), &[7, 8, 9], "the reused slot holds the new view");
        assert_eq!(s.bytes(), 6, "no growth when a slot is free");
        assert_ne!(s.intern(&[1, 2, 3]), b);
    }

    #[test]
    fn kept_views_outlive_their_trajectories_and_are_found_by_hash() {
        let mut s = ViewStore::new(InputShape::new(1, 3, 1));
        s.set_keep(2);
        let a = s.intern(&[1, 2, 3]);
        let b = s.intern(&[4, 5, 6]);
        let c = s.intern(&[7, 8, 9]);
        assert_eq!(s.keep_new(), 2, "room for two");
        assert_eq!(s.kept(), &[view_hash(&[1, 2, 3]), view_hash(&[4, 5, 6])]);
        assert_eq!(s.keep_new(), 0, "nothing new");
        for id in [a, b, c] {
            s.release(id);
        }
        assert_eq!(s.live(), 2, "the kept two stay, the third is freed");
        assert_eq!(s.acquire(view_hash(&[4, 5, 6])), Some(b));
        assert!(s.holds(view_hash(&[1, 2, 3])) && !s.holds(view_hash(&[7, 8, 9])));
        assert_eq!(s.acquire(view_hash(&[7, 8, 9])), None, "freed");
        assert_eq!(s.acquire(12345), None, "never stored");
        let d = s.intern(&[7, 8, 9]);
        assert_eq!(s.acquire(view_hash(&[7, 8, 9])), None, "stored but not kept: not announced, not acquired");
        assert_eq!(s.keep_new(), 0, "the store keeps no more than asked");
        s.release(d);
        assert_eq!(s.live(), 2);
    }

    #[test]
    fn a_store_that_keeps_nothing_tracks_nothing() {
        let mut s = ViewStore::new(InputShape::new(1, 3, 1));
        s.intern(&[1, 2, 3]);
        assert_eq!((s.keep_new(), s.kept().len()), (0, 0));
        assert!(s.fresh.is_empty());
    }

    #[test]
    fn pooled_views_are_stored_instead_of_pixels() {
        // 2x4 views pooled by 2: a byte per 2x2 block.
        let mut s = ViewStore::new(InputShape::new(2, 4, 2));
        let a = s.intern(&[0, 255, 10, 20, 255, 0, 30, 40]);
        assert_eq!(s.pooled(a), &[128, 25]);
        assert_eq!(s.bytes(), 2, "8 pixels kept as 2 bytes");
        // Different pixels, same pooled view: still two views (the hash is of the pixels), each
        // stored as what the network sees.
        let b = s.intern(&[255, 0, 10, 20, 0, 255, 30, 40]);
        assert_ne!(a, b);
        assert_eq!(s.pooled(b), s.pooled(a));
    }
}
