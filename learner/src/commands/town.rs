//! `town`: writes a generated town (`--map generate:NxM[:seed=S]`) as a CARLA planner file, so
//! it can be kept, inspected or edited; `--map FILE` loads that file back as the same map.

use anyhow::{bail, Context, Result};
use navrl::map::generate::{self, TownSpec};
use navrl::map::graph::Distances;
use navrl::map::planner;

use crate::cli::TownArgs;

pub fn run(args: &TownArgs) -> Result<()> {
    if !generate::is_spec(&args.map) {
        bail!(
            "--map {map}: `town` writes generated towns only; expected {p}NxM or {p}NxM:seed=S (other maps are files already, or built in)",
            map = args.map,
            p = generate::PREFIX
        );
    }
    let spec = TownSpec::parse(&args.map)?;
    let text = generate::planner_text(&spec);
    // The written text itself is parsed, so the numbers printed are those of the file.
    let map = planner::parse(&text, &spec.name(), &spec.to_string())?;
    let diameter = diameter(&Distances::of(&map));
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    navrl::fsutil::write_atomic(&args.out, text.as_bytes()).with_context(|| format!("writing {}", args.out.display()))?;
    println!("{spec}: {} nodes, diameter {diameter} actions; wrote {}", map.len(), args.out.display());
    Ok(())
}

/// The longest shortest path between two nodes, in actions.
fn diameter(d: &Distances) -> usize {
    d.histogram().len().saturating_sub(1)
}
