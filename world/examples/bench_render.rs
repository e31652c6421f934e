//! Times the reference renderer and the fast renderer side by side (see
//! `navworld::render::bench`): per condition kind, the median and 10th-90th percentile
//! milliseconds per view of each, and their ratio.
//!
//! `cargo run -p world --release --example bench_render -- [--quick] [--views N] [--map SPEC]`;
//! `NAVRL_RENDER_SSE2=1` times the fast renderer's baseline SSE2 path instead of AVX2.
//! `--only reference|exact|interpolated` renders the views with that renderer alone and times
//! nothing, for a profiler (`perf record`).

use navworld::map::Map;
use navworld::render::bench::{self, BenchOptions};
use navworld::render::{Condition, Family, FastRenderer, GroundShading};

fn main() {
    if let Err(e) = run() {
        eprintln!("bench_render: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let mut args = std::env::args().skip(1);
    let mut opts = BenchOptions::full();
    let mut only = None;
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--quick" => opts.views = BenchOptions::quick().views,
            "--views" => {
                let v = value()?;
                opts.views = v.parse().ok().filter(|&n: &usize| n > 0).ok_or_else(|| format!("--views: expected a positive integer, got '{v}'"))?;
            }
            "--map" => opts.map = value()?,
            "--only" => only = Some(value()?),
            "-h" | "--help" => {
                println!("bench_render [--quick] [--views N] [--map SPEC] [--only reference|exact|interpolated]");
                return Ok(());
            }
            other => return Err(format!("unknown argument {other} (expected --quick, --views N, --map SPEC, --only RENDERER)")),
        }
    }
    if let Some(which) = only {
        return render_only(&opts, &which);
    }
    let report = bench::run(&opts).map_err(|e| e.to_string())?;
    print!("{report}");
    if report.rows.iter().any(|r| r.differing_views > 0) {
        eprintln!("the two renderers disagreed on some views");
        std::process::exit(1);
    }
    Ok(())
}

/// Renders `opts.views` drawn views per family with one renderer, untimed.
fn render_only(opts: &BenchOptions, which: &str) -> Result<(), String> {
    let map = Map::load(&opts.map).map_err(|e| e.to_string())?;
    let geometry = map.geometry.as_ref().ok_or_else(|| format!("{}: the map has no road geometry to render", opts.map))?;
    let poses: Vec<_> = map.nodes.iter().filter_map(|n| n.pose).collect();
    if poses.is_empty() {
        return Err(format!("{}: no node has a camera pose to render", opts.map));
    }
    let ground = match which {
        "interpolated" => GroundShading::Interpolated,
        "exact" | "reference" => GroundShading::Exact,
        other => return Err(format!("--only {other}: expected reference, exact or interpolated")),
    };
    let fast = FastRenderer::new(geometry, &opts.settings).with_ground(ground);
    let (w, h) = fast.size();
    let mut out = vec![0u8; (w * h) as usize];
    for f in Family::ALL {
        for i in 0..opts.views {
            let c = Condition::draw(0xBE7C_0000 + i as u64, &[f]);
            let pose = &poses[i % poses.len()];
            if which == "reference" {
                std::hint::black_box(fast.reference().render(pose, &c));
            } else {
                fast.render_into(pose, &c, &mut out);
                std::hint::black_box(&out);
            }
        }
    }
    Ok(())
}
