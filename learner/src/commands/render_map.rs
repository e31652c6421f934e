//! `render-map`: every node's view as PNG, the overview picture, and the map in the TOML map
//! format, so that `--map DIR/map.toml` loads back exactly the same environment; with
//! `--conditions K`, contact sheets of the views under drawn rendering conditions too.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use navrl::env::{views::render_settings, World};
use navrl::map::{dataset, picture};

use super::contact;
use crate::cli::RenderMapArgs;

pub fn run(args: &RenderMapArgs) -> Result<()> {
    let cfg = args.config.resolve()?;
    let started = std::time::Instant::now();
    let world = World::from_config(&cfg.world())?;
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
    let mut sheets = 0;
    if args.conditions > 0 {
        let started = std::time::Instant::now();
        for (id, sheet) in contact::sheets(&world, &render_settings(&cfg.world()), cfg.render.ground, args.conditions, args.nodes.as_deref())? {
            let encoded = png(&image::DynamicImage::ImageRgb8(sheet))?;
            files.push((PathBuf::from(format!("contact/node{id:03}.png")), encoded));
            sheets += 1;
        }
        let seconds = started.elapsed().as_secs_f64();
        tracing::info!("{sheets} contact sheets of {} conditions in {seconds:.3} s", args.conditions);
    }
    write_all(&args.out, &files)?;
    let what = if sheets > 0 { format!(", map.toml and {sheets} contact sheets") } else { " and map.toml".to_string() };
    println!("wrote {} views, overview.png{what} to {}", world.map.len(), args.out.display());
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
