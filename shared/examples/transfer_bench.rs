//! Cost of moving one 20-step trajectory of 256x691 views (22 views, ≈3.9 MB) through the
//! transport, against one plain memcpy of the same bytes. One process, one thread: loan,
//! write every view in place, send + notify, wait, receive, read every byte.
//!
//! `cargo run --release --example transfer_bench`

use std::hint::black_box;
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use navrl::protocol::*;
use navrl::trajectory::{StepRecord, TrajectoryMeta, TrajectoryView};

const TRIALS: usize = 50;
const SHAPE: TrajectoryShape = TrajectoryShape { max_steps: 20, height: 256, width: 691 };

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

/// Touches every byte at memory speed (word-wise, vectorisable).
fn checksum(bytes: &[u8]) -> u64 {
    let words = bytes.chunks_exact(8);
    let tail = words.remainder().iter().fold(0u64, |a, &b| a.wrapping_add(b as u64));
    words.fold(tail, |a, w| a.wrapping_add(u64::from_ne_bytes(w.try_into().unwrap_or_default())))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n = SHAPE.view_len();
    let views: Vec<u8> = (0..22 * n).map(|i| (i * 7 % 251) as u8).collect();
    let view = |t: usize| &views[t * n..(t + 1) * n];
    let record = StepRecord { mu: [0.2, 0.3, 0.5], reward: -0.1, action: 1, terminated: 0, _pad: [0; 2] };

    let run_id = format!("bench-{}", std::process::id());
    let ch = TrajectoryChannel { run_id, max_actors: 1, inbox: 4, learner_holds: 1, shape: SHAPE };
    let config = Config::global_config();
    cleanup_stale(config)?;
    let learner = create_node("bench-learner", config)?;
    let actor = create_node("bench-actor", config)?;
    let mut sub = TrajectorySubscriber::new(&learner, &ch)?;
    let publisher = TrajectoryPublisher::new(&actor, &ch, 0, 1)?;

    let (mut total, mut fill, mut transport, mut read) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for seq in 0..TRIALS as u64 + 5 {
        let t0 = Instant::now();
        let mut t = publisher.loan()?;
        t.set_goal_view(view(21))?;
        t.push_state_view(view(0))?;
        for i in 0..20 {
            t.push_step(record)?;
            t.push_state_view(view(i + 1))?;
        }
        let t1 = Instant::now();
        t.send(TrajectoryMeta { actor_id: 0, seq, ..Default::default() })?;
        assert_eq!(sub.wait(Duration::from_secs(5))?, WaitOutcome::Ready);
        let got = sub.receive()?.ok_or("no trajectory")?;
        let t2 = Instant::now();
        let sum = (0..=20).map(|i| checksum(got.state_view(i))).sum::<u64>() + checksum(got.goal_view());
        black_box((sum, got.steps()[19]));
        let t3 = Instant::now();
        drop(got);
        if seq >= 5 {
            // the first trials touch fresh shared-memory pages
            total.push(t3 - t0);
            fill.push(t1 - t0);
            transport.push(t2 - t1);
            read.push(t3 - t2);
        }
    }

    let mut dst = vec![0u8; views.len()];
    let mut copy = Vec::new();
    for _ in 0..TRIALS + 5 {
        let t0 = Instant::now();
        dst.copy_from_slice(black_box(&views));
        black_box(&mut dst);
        copy.push(t0.elapsed());
    }
    copy.drain(..5);

    let (total, copy) = (median(total), median(copy));
    println!("trajectory: {} bytes payload, {} bytes of views; medians of {TRIALS} trials", SHAPE.payload_len().unwrap_or(0), views.len());
    println!("  loan + write in place : {:>8.1} µs", median(fill).as_secs_f64() * 1e6);
    println!("  send + wait + receive : {:>8.1} µs", median(transport).as_secs_f64() * 1e6);
    println!("  read all bytes        : {:>8.1} µs", median(read).as_secs_f64() * 1e6);
    println!("  end to end            : {:>8.1} µs", total.as_secs_f64() * 1e6);
    println!("  one memcpy            : {:>8.1} µs", copy.as_secs_f64() * 1e6);
    println!("  ratio end to end / memcpy: {:.2}x", total.as_secs_f64() / copy.as_secs_f64());
    Ok(())
}
