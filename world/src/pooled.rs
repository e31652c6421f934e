//! The pooled view: a view averaged down by a whole factor, one byte per block. It is what the
//! agent's network sees (as `value / 255`), what a trajectory carries and what the replay stores,
//! and what the Python environment offers as its small observation.

/// Sizes of a view and of the network input made from it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct InputShape {
    /// The view, in pixels.
    pub height: u32,
    pub width: u32,
    /// Average-pool factor (1 keeps the view's size); a partial last block is dropped, as
    /// `avg_pool2d` without ceil mode does.
    pub downsample: u32,
}

impl InputShape {
    pub fn new(height: u32, width: u32, downsample: u32) -> InputShape {
        assert!(downsample >= 1, "downsample is validated to be at least 1");
        InputShape { height, width, downsample }
    }
    pub fn net_height(&self) -> usize {
        (self.height / self.downsample) as usize
    }
    pub fn net_width(&self) -> usize {
        (self.width / self.downsample) as usize
    }
    /// f32 values of one network input.
    pub fn input_len(&self) -> usize {
        self.net_height() * self.net_width()
    }
    /// u8 pixels of one view.
    pub fn pixels(&self) -> usize {
        self.height as usize * self.width as usize
    }
}

/// Writes the pooled view of `pixels` (a `height x width` view, row-major) into `out`: each
/// `downsample x downsample` block's mean, rounded to the nearest grey level. This is what the
/// network sees (as `value / 255`), and what the replay stores: a byte per network input.
pub fn pool(shape: InputShape, pixels: &[u8], out: &mut [u8]) {
    assert_eq!(pixels.len(), shape.pixels(), "view size differs from the input shape");
    assert_eq!(out.len(), shape.input_len(), "output size differs from the input shape");
    let (k, w) = (shape.downsample as usize, shape.width as usize);
    let (oh, ow) = (shape.net_height(), shape.net_width());
    if k == 1 {
        for (o, row) in out.chunks_exact_mut(ow).zip(pixels.chunks_exact(w)) {
            o.copy_from_slice(&row[..ow]);
        }
        return;
    }
    let area = (k * k) as u32;
    // Integer sums and round-half-up division are exact: the same bytes on every machine.
    let mut sums = vec![0u32; ow];
    for oy in 0..oh {
        sums.iter_mut().for_each(|s| *s = 0);
        for dy in 0..k {
            let row = &pixels[(oy * k + dy) * w..][..ow * k];
            for (s, block) in sums.iter_mut().zip(row.chunks_exact(k)) {
                *s += block.iter().map(|&p| p as u32).sum::<u32>();
            }
        }
        for (o, &s) in out[oy * ow..(oy + 1) * ow].iter_mut().zip(&sums) {
            *o = ((s + area / 2) / area) as u8;
        }
    }
}

/// The network's value of a pooled grey level.
#[inline]
pub fn dequantize(q: u8) -> f32 {
    q as f32 / 255.0
}

/// Every view of `views` pooled, one `shape.input_len()` row per view in view order.
pub fn pool_views(shape: InputShape, views: &crate::env::ViewSet) -> Vec<u8> {
    let n = shape.input_len();
    let mut pooled = vec![0u8; views.len() * n];
    for (i, out) in pooled.chunks_exact_mut(n.max(1)).enumerate().take(views.len()) {
        pool(shape, views.view(i), out);
    }
    pooled
}
