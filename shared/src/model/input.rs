//! The network's input: a view averaged down by `model.downsample` and scaled to [0, 1].
//!
//! This is a fixed function of the pixels, so it is computed once per distinct view (when the
//! replay buffer first stores it, or once per map node for acting and evaluation) instead of
//! inside every forward pass: at 256x691 the u8-to-float conversion and the pooling of the full
//! image cost more than the whole conv stack on the pooled one.

use crate::env::ViewSet;

pub use navworld::pooled::{dequantize, pool, pool_views, InputShape};

/// Writes the network input of `pixels` into `out`: the [`pool`]ed view scaled to [0, 1].
pub fn preprocess(shape: InputShape, pixels: &[u8], out: &mut [f32]) {
    out.copy_from_slice(&ViewInput::of(shape, pixels).values);
}

/// One picture's network input in both forms, made once per picture: the pooled bytes (what a
/// trajectory carries and the replay stores) and the network's values.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewInput {
    pub pooled: Vec<u8>,
    pub values: Vec<f32>,
}

impl ViewInput {
    pub fn of(shape: InputShape, pixels: &[u8]) -> ViewInput {
        let mut pooled = vec![0u8; shape.input_len()];
        pool(shape, pixels, &mut pooled);
        ViewInput::of_pooled(pooled)
    }

    /// The input of bytes pooled already (a picture drawn pooled: [`navworld::env::Shown::Fresh`]).
    pub fn of_pooled(pooled: Vec<u8>) -> ViewInput {
        let values = pooled.iter().map(|&q| dequantize(q)).collect();
        ViewInput { pooled, values }
    }
}

/// The network inputs of a map's node views, computed once: pooled bytes and values.
#[derive(Clone, Debug)]
pub struct NodeInputs {
    shape: InputShape,
    pooled: Vec<u8>,
    data: Vec<f32>,
}

impl NodeInputs {
    pub fn new(views: &ViewSet, downsample: u32) -> NodeInputs {
        let shape = InputShape::new(views.height, views.width, downsample);
        let pooled = pool_views(shape, views);
        let data = pooled.iter().map(|&q| dequantize(q)).collect();
        NodeInputs { shape, pooled, data }
    }
    /// Inputs given directly, one row of `shape.input_len()` values per node (each value's
    /// pooled byte is its nearest grey level).
    pub fn from_rows(shape: InputShape, rows: &[Vec<f32>]) -> NodeInputs {
        assert!(rows.iter().all(|r| r.len() == shape.input_len()), "one network input per row");
        let data = rows.concat();
        let pooled = data.iter().map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8).collect();
        NodeInputs { shape, pooled, data }
    }
    pub fn shape(&self) -> InputShape {
        self.shape
    }
    /// The network's values for node `node`.
    pub fn get(&self, node: usize) -> &[f32] {
        let n = self.shape.input_len();
        &self.data[node * n..(node + 1) * n]
    }
    /// The pooled bytes of node `node`.
    pub fn pooled(&self, node: usize) -> &[u8] {
        let n = self.shape.input_len();
        &self.pooled[node * n..(node + 1) * n]
    }

    /// Each node's content hash, as trajectories and the learner's held views name it: the
    /// hash of its pooled bytes ([`crate::viewstore::view_hash`]).
    pub fn hashes(&self) -> Vec<u64> {
        (0..self.pooled.len() / self.shape.input_len()).map(|n| crate::viewstore::view_hash(self.pooled(n))).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Kind, Tensor};

    #[test]
    fn two_by_two_blocks_by_hand() {
        // 2x5 view, factor 2: one output row of 2 (the fifth column is dropped).
        let px = [0u8, 255, 10, 20, 99, 255, 0, 30, 40, 99];
        let mut out = [0.0f32; 2];
        preprocess(InputShape::new(2, 5, 2), &px, &mut out);
        // (0 + 255 + 255 + 0) / 4 = 127.5 rounds up to 128 grey levels.
        assert!((out[0] - 128.0 / 255.0).abs() < 1e-7, "{out:?}");
        // (10 + 20 + 30 + 40) / 4 = 25 grey levels.
        assert!((out[1] - 25.0 / 255.0).abs() < 1e-7, "{out:?}");
        // Rounding: (1 + 2 + 2 + 2) / 4 = 1.75 rounds to 2; (1 + 1 + 1 + 2) / 4 = 1.25 to 1.
        let mut q = [0u8; 2];
        pool(InputShape::new(2, 4, 2), &[1, 2, 1, 1, 2, 2, 1, 2], &mut q);
        assert_eq!(q, [2, 1]);
    }

    #[test]
    fn node_hashes_name_the_views_as_the_learner_keeps_them() {
        use crate::env::views::ViewSet;
        use crate::viewstore::ViewStore;
        let (h, w) = (8u32, 12u32);
        let images: Vec<image::GrayImage> = (0..3u32).map(|n| image::GrayImage::from_fn(w, h, |x, y| image::Luma([(x * 7 + y * 13 + n * 50) as u8]))).collect();
        let inputs = NodeInputs::new(&ViewSet::from_images(h, w, &images), 2);
        let mut store = ViewStore::new(InputShape::new(h, w, 2));
        store.set_keep(3);
        for n in 0..3 {
            store.intern(inputs.pooled(n));
        }
        store.keep_new();
        let hashes = inputs.hashes();
        assert_eq!(hashes.len(), 3);
        assert!(hashes.iter().all(|&x| store.holds(x)), "an announced hash the learner does not hold sends every view in full");
        // Not the hashes of the pictures: trajectories carry pooled bytes.
        assert!((0..3).all(|n| !store.holds(crate::viewstore::view_hash(&images[n]))));
    }

    #[test]
    fn matches_libtorch_avg_pool_of_the_scaled_view() {
        let (h, w) = (26u32, 43u32);
        let px: Vec<u8> = (0..h * w).map(|i| ((i * 37 + i / 7) % 256) as u8).collect();
        for k in [1u32, 2, 4] {
            let shape = InputShape::new(h, w, k);
            let mut out = vec![0.0; shape.input_len()];
            preprocess(shape, &px, &mut out);
            let x = Tensor::from_slice(&px).view([1, 1, h as i64, w as i64]).to_kind(Kind::Float) / 255.0;
            let k = k as i64;
            let want = x.avg_pool2d([k, k], [k, k], [0, 0], false, true, None);
            assert_eq!(want.size(), vec![1, 1, shape.net_height() as i64, shape.net_width() as i64]);
            let want = Vec::<f32>::try_from(want.flatten(0, -1)).unwrap();
            // Within half a grey level: the pooled view is rounded to whole grey levels.
            for (a, b) in out.iter().zip(&want) {
                assert!((a - b).abs() <= 0.5 / 255.0 + 1e-6, "factor {k}: {a} vs {b}");
            }
        }
    }
}
