//! Distinct views stored once, found by content hash. A topological map shows only a few
//! distinct images while a replay buffer holds hundreds of thousands of steps: steps keep a
//! `u32` view id, and each distinct view lives here once, reference-counted so memory stays
//! bounded by what the live trajectories use. A view is what the network needs and what a
//! trajectory carries: the pooled view ([`crate::model::input::pool`], one byte per network
//! input, 1/16 of the pixels at the default `model.downsample = 4`), made by the actor. The
//! full pixels never reach the learner, which matters where views never repeat (`per_visit`).
//!
//! Views can be *kept*: given a reference that is never released, so that their hashes can
//! be announced to actors, which then send such a view as its hash only
//! ([`acquire`](ViewStore::acquire) finds it again). Only the first `keep` distinct views are
//! kept, so memory stays bounded even when views never repeat.

mod state;

use std::collections::HashMap;

pub use navworld::hash::view_hash;

use crate::model::input::InputShape;

/// View storage with content-addressed ids.
#[derive(Debug, Clone)]
pub struct ViewStore {
    shape: InputShape,
    /// The pooled view of each slot, `shape.input_len()` bytes per slot.
    pooled: Vec<u8>,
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
            pooled: Vec::new(),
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

    /// Bytes of one view: the network input's size.
    pub fn view_len(&self) -> usize {
        self.shape.input_len()
    }

    /// Returns the id of this pooled view, storing it if new, and adds one reference.
    pub fn intern(&mut self, view: &[u8]) -> u32 {
        let m = self.shape.input_len();
        assert_eq!(view.len(), m, "view size differs from the store's");
        let h = view_hash(view);
        if let Some(ids) = self.by_hash.get(&h) {
            // Compare the bytes too: a hash collision must not merge two different views.
            if let Some(&id) = ids.iter().find(|&&id| self.pooled(id) == view) {
                self.refs[id as usize] += 1;
                return id;
            }
        }
        let id = match self.free.pop() {
            Some(id) => {
                self.pooled[id as usize * m..(id as usize + 1) * m].copy_from_slice(view);
                id
            }
            None => {
                self.pooled.extend_from_slice(view);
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

    /// Slots, live or free.
    pub fn slots(&self) -> usize {
        self.refs.len()
    }

    /// References view `id` has (0: a free slot).
    pub fn references(&self, id: u32) -> u32 {
        self.refs[id as usize]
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
    fn equal_views_share_an_id_and_slots_are_reused() {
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
    fn views_are_pooled_inputs_and_pictures_that_pool_alike_share_one() {
        // 2x4 pictures pooled by 2: a view is a byte per 2x2 block.
        use crate::model::input::pool;
        let shape = InputShape::new(2, 4, 2);
        let mut s = ViewStore::new(shape);
        assert_eq!(s.view_len(), 2);
        let (mut pa, mut pb) = ([0u8; 2], [0u8; 2]);
        pool(shape, &[0, 255, 10, 20, 255, 0, 30, 40], &mut pa);
        pool(shape, &[255, 0, 10, 20, 0, 255, 30, 40], &mut pb);
        let a = s.intern(&pa);
        assert_eq!(s.pooled(a), &[128, 25]);
        assert_eq!(s.bytes(), 2, "8 pixels kept as 2 bytes");
        // Different pixels, the same network input: one view, as the network cannot tell them apart.
        assert_eq!(s.intern(&pb), a);
        assert_eq!((s.live(), s.bytes()), (1, 2));
    }
}
