//! `render-map`: every node's view as PNG, the overview picture, and the map in the TOML map
//! format, so that `--map DIR/map.toml` loads back exactly the same environment.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use navrl::env::World;
use navrl::map::{dataset, picture};

use crate::cli::RenderMapArgs;

pub fn run(args: &RenderMapArgs) -> Result<()> {
    let cfg = args.config.resolve()?;
    let started = std::time::Instant::now();
    let world = World::from_config(&cfg)?;
    tracing::info!("{}", world.summary());
    tracing::info!("views ready in {:.3} s", started.elapsed().as_secs_f64());
    for (a, b) in world.views.identical_pairs() {
        tracing::warn!("nodes {} and {} have identical views: the agent cannot tell them apart", world.map.nodes[a].id, world.map.nodes[b].id);
    }

    // Encode everything before touching the disk, so a failure leaves nothing half-written.
    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let mut rel_paths = Vec::new();
    for (i, node) in world.map.nodes.iter().enumerate() {
        let rel = PathBuf::from(format!("views/node{:03}.png", node.id));
        files.push((rel.clone(), png(&image::DynamicImage::ImageLuma8(world.views.image(i)))?));
        rel_paths.push(rel);
    }
    files.push(("overview.png".into(), png(&image::DynamicImage::ImageRgb8(picture::overview(&world.map)))?));
    files.push(("map.toml".into(), dataset::to_toml(&world.map, &rel_paths).into_bytes()));
    write_all(&args.out, &files)?;
    println!("wrote {} views, overview.png and map.toml to {}", world.map.len(), args.out.display());
    Ok(())
}

fn png(img: &image::DynamicImage) -> Result<Vec<u8>> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).context("encoding PNG")?;
    Ok(buf.into_inner())
}

fn write_all(dir: &Path, files: &[(PathBuf, Vec<u8>)]) -> Result<()> {
    for (rel, bytes) in files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        navrl::fsutil::write_atomic(&path, bytes)?;
    }
    Ok(())
}
