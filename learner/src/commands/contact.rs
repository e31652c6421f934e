//! Contact sheets for `render-map --conditions K`: one node's reference view beside the same
//! place under K drawn rendering conditions, at half size and labelled with each condition's
//! family and seed, so what the conditions do can be seen at a glance.

use anyhow::{bail, Result};
use image::{GrayImage, Rgb, RgbImage};
use navrl::env::World;
use navrl::map::ViewSource;
use navrl::render::{font, Condition, FastRenderer, GroundShading, RenderSettings};

/// Tiles per row of a sheet.
pub const COLUMNS: u32 = 3;
/// Tiles are the views shrunk by this factor (a box average), to keep the files small.
pub const SHRINK: u32 = 2;
/// Height of the label strip above each tile: one line of the built-in font and a margin.
pub const LABEL_HEIGHT: u32 = font::LINE_HEIGHT + 4;
/// Space between tiles and around the sheet's edge, pixels.
pub const GAP: u32 = 4;
/// The k-th condition of node `id` is drawn from seed `id * SEEDS_PER_NODE + k`.
pub const SEEDS_PER_NODE: u64 = 1000;
const BACKGROUND: Rgb<u8> = Rgb([24, 24, 24]);
const LABEL: Rgb<u8> = Rgb([255, 220, 120]);

/// The seed of node `id`'s `k`-th condition (`k` from 1).
pub fn seed(id: u32, k: u32) -> u64 {
    u64::from(id) * SEEDS_PER_NODE + u64::from(k)
}

/// One sheet per chosen node (node ids `nodes`, or every node), as (node id, sheet), its drawn
/// conditions' ground shaded as `ground` says.
pub fn sheets(
    world: &World,
    settings: &RenderSettings,
    ground: GroundShading,
    conditions: u32,
    nodes: Option<&[u32]>,
) -> Result<Vec<(u32, RgbImage)>> {
    let map = &world.map;
    let chosen: Vec<usize> = match nodes {
        None => (0..map.len()).collect(),
        Some(ids) => ids
            .iter()
            .map(|&id| map.index_of(id).ok_or_else(|| anyhow::anyhow!("--nodes: {}: no node with id {id}", map.source)))
            .collect::<Result<_>>()?,
    };
    let Some(geometry) = map.geometry.as_ref() else {
        bail!("--conditions: {} has no road geometry to render conditions from", map.source);
    };
    let renderer = FastRenderer::new(geometry, settings).with_ground(ground);
    let mut out = Vec::with_capacity(chosen.len());
    for i in chosen {
        let node = &map.nodes[i];
        let (ViewSource::Rendered, Some(pose)) = (&node.view, node.pose) else {
            bail!("--conditions: {}: node {} shows an image file, not a rendered view", map.source, node.id);
        };
        let mut tiles = vec![("reference".to_string(), world.views.image(i))];
        for k in 1..=conditions {
            let c = Condition::draw(seed(node.id, k), &[]);
            let family = c.family.map_or("reference", |f| f.name());
            tiles.push((format!("{family} {}", c.seed), renderer.render(&pose, &c)));
        }
        out.push((node.id, layout(&tiles)));
    }
    Ok(out)
}

/// Pixel size of a sheet of `tiles` views of `width x height`.
pub fn sheet_size(tiles: u32, width: u32, height: u32) -> (u32, u32) {
    let (tw, th) = tile_size(width, height);
    let (cols, rows) = (tiles.clamp(1, COLUMNS), tiles.max(1).div_ceil(COLUMNS));
    (cols * tw + (cols + 1) * GAP, rows * (th + LABEL_HEIGHT) + (rows + 1) * GAP)
}

fn tile_size(width: u32, height: u32) -> (u32, u32) {
    ((width / SHRINK).max(1), (height / SHRINK).max(1))
}

/// Lays the labelled tiles out in rows of [`COLUMNS`].
fn layout(tiles: &[(String, GrayImage)]) -> RgbImage {
    let (w, h) = tiles[0].1.dimensions();
    let (tw, th) = tile_size(w, h);
    let (sw, sh) = sheet_size(tiles.len() as u32, w, h);
    let mut sheet = RgbImage::from_pixel(sw, sh, BACKGROUND);
    for (i, (label, img)) in tiles.iter().enumerate() {
        let (col, row) = (i as u32 % COLUMNS, i as u32 / COLUMNS);
        let x = GAP + col * (tw + GAP);
        let y = GAP + row * (th + LABEL_HEIGHT + GAP);
        font::draw_text(&mut sheet, x as i32 + 1, y as i32 + 2, label, 1, LABEL);
        for (px, py, p) in shrink(img, tw, th).enumerate_pixels() {
            sheet.put_pixel(x + px, y + LABEL_HEIGHT + py, Rgb([p[0]; 3]));
        }
    }
    sheet
}

/// `img` shrunk to `tw x th` by averaging each block of [`SHRINK`] x [`SHRINK`] pixels (those
/// that exist: an odd last row or column is dropped, a tiny image is kept whole).
fn shrink(img: &GrayImage, tw: u32, th: u32) -> GrayImage {
    GrayImage::from_fn(tw, th, |x, y| {
        let (mut sum, mut n) = (0u32, 0u32);
        for dy in 0..SHRINK {
            for dx in 0..SHRINK {
                let (sx, sy) = (x * SHRINK + dx, y * SHRINK + dy);
                if sx < img.width() && sy < img.height() {
                    sum += u32::from(img.get_pixel(sx, sy)[0]);
                    n += 1;
                }
            }
        }
        image::Luma([(sum + n / 2).checked_div(n).unwrap_or(0) as u8])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheets_are_three_tiles_wide_at_half_size() {
        // 691 x 256 views shrink to 345 x 128 tiles; 4 tiles make two rows of three.
        assert_eq!(sheet_size(4, 691, 256), (3 * 345 + 4 * GAP, 2 * (128 + LABEL_HEIGHT) + 3 * GAP));
        assert_eq!(sheet_size(1, 691, 256), (345 + 2 * GAP, 128 + LABEL_HEIGHT + 2 * GAP));
        let tiles = vec![("a".to_string(), GrayImage::from_pixel(6, 4, image::Luma([200]))); 2];
        let sheet = layout(&tiles);
        assert_eq!(sheet.dimensions(), sheet_size(2, 6, 4));
        assert_eq!(sheet.get_pixel(GAP, GAP + LABEL_HEIGHT)[0], 200, "the tile is drawn below its label");
        assert_eq!(
            shrink(&GrayImage::from_fn(2, 2, |x, y| image::Luma([(x * 100 + y * 10) as u8])), 1, 1)[(0, 0)][0],
            55
        );
        assert_eq!(seed(7, 3), 7003);
    }
}
