//! The grayscale views of a map's nodes, all at one size, stored contiguously.

use image::imageops::FilterType;
use image::GrayImage;

use crate::config::WorldConfig;
use crate::map::{Map, MapError, ViewSource};
use crate::render::fast::render_views;
use crate::render::{Condition, RenderSettings};

/// One `height x width` u8 image per node, row-major, node after node.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewSet {
    pub height: u32,
    pub width: u32,
    data: Vec<u8>,
    /// Views before any [`with_variants`](Self::with_variants): one per node.
    references: usize,
}

impl ViewSet {
    pub fn len(&self) -> usize {
        self.data.len() / self.pixels_per_view()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn pixels_per_view(&self) -> usize {
        self.height as usize * self.width as usize
    }
    pub fn view(&self, node: usize) -> &[u8] {
        let n = self.pixels_per_view();
        &self.data[node * n..(node + 1) * n]
    }
    pub fn image(&self, node: usize) -> GrayImage {
        GrayImage::from_raw(self.width, self.height, self.view(node).to_vec()).expect("sizes match by construction")
    }

    /// Builds views from images.
    pub fn from_images(height: u32, width: u32, images: &[GrayImage]) -> ViewSet {
        let mut data = Vec::with_capacity(images.len() * height as usize * width as usize);
        for img in images {
            assert_eq!(img.dimensions(), (width, height), "ViewSet::from_images needs equal sizes");
            data.extend_from_slice(img.as_raw());
        }
        ViewSet { height, width, data, references: images.len() }
    }

    /// Loads image files (grayscale, resized to the configured size) and renders the rest.
    pub fn load(map: &Map, height: u32, width: u32, render: &RenderSettings) -> Result<ViewSet, MapError> {
        let mut images: Vec<Option<GrayImage>> = vec![None; map.len()];
        let mut to_render = Vec::new();
        for (i, node) in map.nodes.iter().enumerate() {
            match &node.view {
                ViewSource::Image(path) => images[i] = Some(load_image(map, node.id, path, height, width)?),
                ViewSource::Rendered => to_render.push(i),
            }
        }
        if !to_render.is_empty() {
            let geometry = map.geometry.as_ref().expect("Map::from_parts checked rendered nodes have geometry");
            let poses: Vec<_> = to_render.iter().map(|&i| map.nodes[i].pose.expect("checked on load")).collect();
            let settings = RenderSettings { width, height, ..render.clone() };
            for (i, img) in to_render.iter().zip(render_views(geometry, &poses, &settings)) {
                images[*i] = Some(img);
            }
        }
        let images: Vec<GrayImage> = images.into_iter().map(|i| i.expect("every node got a view")).collect();
        Ok(ViewSet::from_images(height, width, &images))
    }

    /// These views followed by one view per `plan` entry: `(node, Some(condition))` rendered
    /// by `render`, `(node, None)` a copy of the node's view (an image file's node). Renders run
    /// on every core; the result does not depend on how many.
    pub fn with_variants<F>(mut self, plan: &[(usize, Option<Condition>)], render: F) -> ViewSet
    where
        F: Fn(usize, &Condition) -> GrayImage + Sync,
    {
        let n = self.pixels_per_view();
        let start = self.data.len();
        self.data.resize(start + plan.len() * n, 0);
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(plan.len().max(1));
        let per = plan.len().div_ceil(threads);
        let (base, out) = self.data.split_at_mut(start);
        let base: &[u8] = base;
        std::thread::scope(|scope| {
            for (chunk, dst) in plan.chunks(per.max(1)).zip(out.chunks_mut(per.max(1) * n)) {
                let render = &render;
                scope.spawn(move || {
                    for ((node, cond), px) in chunk.iter().zip(dst.chunks_exact_mut(n)) {
                        match cond {
                            Some(c) => px.copy_from_slice(render(*node, c).as_raw()),
                            None => px.copy_from_slice(&base[node * n..(node + 1) * n]),
                        }
                    }
                });
            }
        });
        self
    }

    /// Pairs of nodes whose reference views are byte-identical (the agent cannot tell them apart).
    pub fn identical_pairs(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for a in 0..self.references {
            for b in a + 1..self.references {
                if self.view(a) == self.view(b) {
                    out.push((a, b));
                }
            }
        }
        out
    }
}

/// The renderer settings a configuration asks for.
pub fn render_settings(cfg: &WorldConfig) -> RenderSettings {
    RenderSettings {
        width: cfg.env.image_width,
        height: cfg.env.image_height,
        fov_deg: cfg.render.fov_deg,
        camera_height_m: cfg.render.camera_height_m,
        seed: cfg.render.seed,
    }
}

fn load_image(map: &Map, node: u32, path: &std::path::Path, height: u32, width: u32) -> Result<GrayImage, MapError> {
    let err = |message: String| MapError::Image { file: map.source.clone(), node, image: path.to_path_buf(), message };
    let reader = image::ImageReader::open(path).map_err(|e| err(format!("cannot open: {e}")))?;
    let reader = reader.with_guessed_format().map_err(|e| err(format!("cannot read: {e}")))?;
    let img = reader.decode().map_err(|e| err(format!("not a readable image: {e}")))?;
    let gray = img.to_luma8();
    if gray.dimensions() == (width, height) {
        return Ok(gray);
    }
    if gray.width() == 0 || gray.height() == 0 {
        return Err(err("image has no pixels".into()));
    }
    Ok(image::imageops::resize(&gray, width, height, FilterType::Triangle))
}
