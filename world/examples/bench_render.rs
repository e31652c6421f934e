//! Times the reference renderer and the fast renderer side by side (see
//! `navworld::render::bench`): per condition kind, the median and 10th-90th percentile
//! milliseconds per view of each, and their ratio.
//!
//! `cargo run -p world --release --example bench_render -- [--quick] [--views N] [--map SPEC]`;
//! `NAVRL_RENDER_SSE2=1` times the fast renderer's baseline SSE2 path instead of AVX2.

use navworld::render::bench::{self, BenchOptions};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut opts = BenchOptions::full();
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--quick" => opts.views = BenchOptions::quick().views,
            "--views" => opts.views = value().parse().expect("--views: an integer"),
            "--map" => opts.map = value(),
            other => panic!("unknown argument {other} (expected --quick, --views N, --map SPEC)"),
        }
    }
    let report = bench::run(&opts).unwrap_or_else(|e| panic!("{e}"));
    print!("{report}");
    if report.rows.iter().any(|r| r.differing_views > 0) {
        eprintln!("the two renderers disagreed on some views");
        std::process::exit(1);
    }
}
