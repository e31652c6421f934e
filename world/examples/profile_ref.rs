use navworld::map::Map;
use navworld::render::{Condition, Family, FastRenderer, RenderSettings};
fn main() {
    let which = std::env::args().nth(1).unwrap_or("ref".into());
    let fast_only = std::env::args().nth(2).map_or(false, |a| a == "fast");
    let map = Map::load("builtin:town02").unwrap();
    let poses: Vec<_> = map.nodes.iter().map(|n| n.pose.unwrap()).collect();
    let r = FastRenderer::new(map.geometry.as_ref().unwrap(), &RenderSettings::default());
    let cond = |round: u64, i: usize| match which.as_str() {
        "ref" => Condition::reference(),
        f => Condition::draw(round * 100 + i as u64, &[Family::from_name(f).unwrap()]),
    };
    let (mut tr, mut tf) = (0.0, 0.0);
    let mut n = 0;
    let mut out = vec![0u8; 691 * 256];
    for round in 0..6u64 {
        for (i, p) in poses.iter().enumerate() {
            let c = cond(round, i);
            if !fast_only {
                let t = std::time::Instant::now();
                std::hint::black_box(r.reference().render(p, &c));
                tr += t.elapsed().as_secs_f64();
            }
            let t = std::time::Instant::now();
            r.render_into(p, &c, &mut out);
            std::hint::black_box(&out);
            tf += t.elapsed().as_secs_f64();
            n += 1;
        }
    }
    println!("{which}: ref {:.3} ms/view, fast {:.3} ms/view, ratio {:.2}", tr * 1e3 / n as f64, tf * 1e3 / n as f64, tr / tf);
}
