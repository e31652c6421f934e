//! Converts a CARLA planner file into the project's TOML map format (views rendered from the
//! geometry). This is how `world/maps/town02/town02.toml` was made:
//! `cargo run --release -p shared --example convert_planner -- world/maps/town02/Town02_planner.txt town02`
use navrl::map::{dataset, planner};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 3 {
        return Err("usage: convert_planner PLANNER_FILE NAME".into());
    }
    let text = std::fs::read_to_string(&args[1]).map_err(|e| format!("{}: {e}", args[1]))?;
    let map = planner::parse(&text, &args[2], &args[1])?;
    print!("{}", dataset::to_toml(&map, &[]));
    Ok(())
}
