//! A view store in a checkpoint: each live view's bytes once, with its slot, reference count
//! and hash, and the free slots in the order they will be reused, so that a restored store
//! hands out the same ids as the saved one would have.

use std::collections::HashMap;

use super::{view_hash, ViewStore};
use crate::snapshot::{Reader, SnapshotError, Writer};

impl ViewStore {
    /// Writes the store; freed slots are written without their (stale) bytes.
    pub fn save_state(&self, w: &mut Writer) {
        let m = self.shape.input_len();
        w.u64(m as u64);
        w.u64(self.refs.len() as u64);
        for (id, &r) in self.refs.iter().enumerate() {
            w.u32(r);
            if r > 0 {
                w.bytes(&self.pooled[id * m..(id + 1) * m]);
            }
        }
        w.u64(self.free.len() as u64);
        for &id in &self.free {
            w.u32(id);
        }
        // Each hash's slots in the order they were stored: with a hash two views share, which
        // one a lookup meets first.
        let mut by_hash: Vec<(&u64, &Vec<u32>)> = self.by_hash.iter().collect();
        by_hash.sort_unstable();
        w.u64(by_hash.len() as u64);
        for (&h, ids) in by_hash {
            w.u64(h);
            w.u64(ids.len() as u64);
            for &id in ids {
                w.u32(id);
            }
        }
        w.u64(self.keep as u64);
        w.u64(self.kept.len() as u64);
        for &h in &self.kept {
            w.u64(h);
            w.u32(self.kept_ids[&h]);
        }
        w.u64(self.fresh.len() as u64);
        for &id in &self.fresh {
            w.u32(id);
        }
    }

    /// Restores what [`save_state`](Self::save_state) wrote into this (empty) store of the
    /// same view size.
    pub fn load_state(&mut self, r: &mut Reader) -> Result<(), SnapshotError> {
        let m = self.shape.input_len();
        let saved = r.len("view size")?;
        if saved != m {
            return Err(Reader::mismatch("view size", format!("views of {saved} bytes, but this network's have {m} (another picture size or model.downsample?)")));
        }
        let slots = r.len("view slots")?;
        let (mut pooled, mut refs, mut hashes) = (vec![0u8; slots * m], Vec::with_capacity(slots), vec![0u64; slots]);
        for id in 0..slots {
            let n = r.u32("view references")?;
            if n > 0 {
                let b = r.bytes("view bytes")?;
                if b.len() != m {
                    return Err(Reader::mismatch("view bytes", format!("{} bytes where a view has {m}", b.len())));
                }
                pooled[id * m..(id + 1) * m].copy_from_slice(b);
                hashes[id] = view_hash(b);
            }
            refs.push(n);
        }
        let slot = |r: &mut Reader, field: &str| -> Result<u32, SnapshotError> {
            let id = r.u32(field)?;
            if (id as usize) < slots {
                Ok(id)
            } else {
                Err(Reader::mismatch(field, format!("slot {id} of {slots}")))
            }
        };
        let free = (0..r.len("free view slots")?).map(|_| slot(r, "free view slot")).collect::<Result<Vec<u32>, _>>()?;
        let mut by_hash = HashMap::new();
        for _ in 0..r.len("view hashes")? {
            let h = r.u64("view hash")?;
            let ids = (0..r.len("views of a hash")?).map(|_| slot(r, "view of a hash")).collect::<Result<Vec<u32>, _>>()?;
            by_hash.insert(h, ids);
        }
        let keep = r.len("views to keep")?;
        let (mut kept, mut kept_ids) = (Vec::new(), HashMap::new());
        for _ in 0..r.len("kept views")? {
            let h = r.u64("kept view hash")?;
            kept.push(h);
            kept_ids.insert(h, slot(r, "kept view slot")?);
        }
        let fresh = (0..r.len("views not yet kept")?).map(|_| slot(r, "view not yet kept")).collect::<Result<Vec<u32>, _>>()?;
        (self.pooled, self.refs, self.hashes, self.free, self.by_hash, self.keep, self.kept, self.kept_ids, self.fresh) =
            (pooled, refs, hashes, free, by_hash, keep, kept, kept_ids, fresh);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::input::InputShape;

    #[test]
    fn a_restored_store_hands_out_the_ids_the_saved_one_would_have() {
        let shape = InputShape::new(1, 3, 1);
        let mut a = ViewStore::new(shape);
        a.set_keep(1);
        let ids: Vec<u32> = (0..5u8).map(|i| a.intern(&[i, i, i])).collect();
        a.keep_new();
        a.release(ids[3]);
        a.release(ids[1]);
        let mut w = Writer::new(b"VIEWTEST", 1);
        a.save_state(&mut w);
        let mut b = ViewStore::new(shape);
        let mut r = Reader::open(&w.bytes, b"VIEWTEST", 1).unwrap();
        b.load_state(&mut r).unwrap();
        r.finish().unwrap();
        assert_eq!((a.live(), a.bytes(), a.kept()), (b.live(), b.bytes(), b.kept()));
        for v in [[9u8, 9, 9], [8, 8, 8], [2, 2, 2], [0, 0, 0]] {
            assert_eq!(a.intern(&v), b.intern(&v), "{v:?}");
        }
        assert_eq!(a.acquire(view_hash(&[0, 0, 0])), b.acquire(view_hash(&[0, 0, 0])));
        let mut other = ViewStore::new(InputShape::new(1, 4, 1));
        let err = other.load_state(&mut Reader::open(&w.bytes, b"VIEWTEST", 1).unwrap()).unwrap_err().to_string();
        assert!(err.starts_with("view size: views of 3 bytes, but this network's have 4"), "{err}");
    }
}
