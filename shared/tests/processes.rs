//! Tests with real processes: an actor child publishing to this process, and a SIGKILLed child
//! whose residue `cleanup_stale` removes. The children are this test binary, rerun with an
//! ignored helper test selected (see `common::child`).

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::{child, child_run, meta, step, view, Domain, GOAL};
use navrl::protocol::*;
use navrl::trajectory::TrajectoryView;

const N: u64 = 6;

fn fill_and_send(publisher: &TrajectoryPublisher, k: u64) {
    let mut t = publisher.loan().unwrap();
    t.set_goal_view(&view(k, GOAL), None).unwrap();
    t.push_state_view(&view(k, 0), None).unwrap();
    for i in 0..3 {
        t.push_step(step(k, i, false)).unwrap();
        t.push_state_view(&view(k, i + 1), None).unwrap();
    }
    assert_eq!(t.send(meta(1, k)).unwrap(), 1, "the learner is connected");
}

#[test]
#[ignore = "helper process of two_processes_actor_to_learner"]
fn child_actor() {
    let Some(run_id) = child_run("actor") else { return };
    let d = Domain::open(&run_id);
    let node = create_node("actor-1", &d.config).unwrap();
    let publisher = TrajectoryPublisher::new(&node, &d.channel(8), 1, 2).unwrap();
    for k in 0..N {
        fill_and_send(&publisher, k);
        // The first half trickles in while the learner blocks in `wait`; the second half is
        // sent after the learner stopped receiving, and read only after this process is gone.
        std::thread::sleep(Duration::from_millis(if k + 1 == N / 2 { 300 } else { 20 }));
    }
}

#[test]
fn two_processes_actor_to_learner() {
    let d = Domain::new();
    {
        let node = create_node("learner", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&node, &d.channel(8)).unwrap();
        let mut actor = child("child_actor", "actor", &d.run_id).stdout(Stdio::null()).spawn().unwrap();
        let mut received = Vec::new();
        let receive_all = |sub: &mut TrajectorySubscriber, received: &mut Vec<u64>| {
            while let Some(t) = sub.receive().unwrap() {
                let k = t.meta().seq;
                assert_eq!(t.meta(), meta(1, k));
                assert_eq!(t.len(), 3);
                for i in 0..=3 {
                    assert_eq!(t.state(i).bytes().unwrap(), &view(k, i)[..]);
                }
                assert_eq!(t.goal().bytes().unwrap(), &view(k, GOAL)[..]);
                assert_eq!(t.steps()[2], step(k, 2, false));
                assert!(t.bootstraps());
                received.push(k);
            }
        };
        let deadline = Instant::now() + Duration::from_secs(30);
        while (received.len() as u64) < N / 2 && Instant::now() < deadline {
            if sub.wait(Duration::from_secs(5)).unwrap() == WaitOutcome::Ready {
                receive_all(&mut sub, &mut received);
            }
        }
        assert_eq!(received, (0..N / 2).collect::<Vec<_>>(), "first half, received while the actor runs");
        assert!(actor.wait().unwrap().success(), "actor child failed");
        assert_eq!(sub.wait(Duration::from_secs(5)).unwrap(), WaitOutcome::Ready);
        receive_all(&mut sub, &mut received);
        assert_eq!(received, (0..N).collect::<Vec<_>>());
        assert_eq!(sub.dropped(), 0);
    }
    d.finish();
}

#[test]
#[ignore = "helper process of sigkilled_actor_residue_is_cleaned"]
fn child_sleeping_actor() {
    let Some(run_id) = child_run("sleeper") else { return };
    let d = Domain::open(&run_id);
    let node = create_node("actor-1", &d.config).unwrap();
    let publisher = TrajectoryPublisher::new(&node, &d.channel(8), 1, 1).unwrap();
    // Also the only learner slot (max_subscribers = 1): a new learner needs it back.
    let _learner = TrajectorySubscriber::new(&node, &d.channel(8)).unwrap();
    let weights = WeightsSubscriber::new(&node, &WeightsChannel { run_id, max_actors: 4, len: 16 }).unwrap();
    let _loan = publisher.loan().unwrap();
    println!("READY");
    std::thread::sleep(Duration::from_secs(60));
    drop(weights);
}

#[test]
fn sigkilled_actor_residue_is_cleaned() {
    let d = Domain::new();
    let mut sleeper = child("child_sleeping_actor", "sleeper", &d.run_id).stdout(Stdio::piped()).spawn().unwrap();
    let lines = BufReader::new(sleeper.stdout.take().unwrap()).lines();
    // libtest prints "test child_sleeping_actor ... " before the child's own output.
    assert!(lines.map_while(Result::ok).any(|l| l.ends_with("READY")), "child did not get ready");
    sleeper.kill().unwrap(); // SIGKILL: no destructor runs
    sleeper.wait().unwrap();

    let left = d.residue();
    assert!(left.iter().any(|p| p.starts_with("/dev/shm")), "expected shared memory left behind: {left:?}");
    assert!(left.iter().any(|p| p.starts_with("/tmp/iceoryx2")), "expected node files left behind: {left:?}");
    // The dead node's directory is named by its id alone; it holds files with our prefix.
    let node_dirs: Vec<_> = left.iter().filter_map(|p| p.parent()).filter(|p| p.parent() == Some(Path::new("/tmp/iceoryx2/nodes"))).map(Path::to_path_buf).collect();
    assert!(!node_dirs.is_empty(), "{left:?}");
    assert_eq!(cleanup_stale(&d.config).unwrap(), 1, "one dead node");
    let left = d.residue();
    assert!(left.iter().all(|p| p.to_string_lossy().ends_with(".global_mgmt")), "after cleanup: {left:?}");
    assert!(node_dirs.iter().all(|p| !p.exists()), "node directories left: {node_dirs:?}");

    {
        // The same service names work again, including the learner slot the dead one held.
        let ch = d.channel(8);
        let node = create_node("actor-1b", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&node, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&node, &ch, 1, 1).unwrap();
        fill_and_send(&publisher, 3);
        assert_eq!(sub.wait(Duration::from_secs(5)).unwrap(), WaitOutcome::Ready);
        assert_eq!(sub.receive().unwrap().unwrap().meta(), meta(1, 3));
    }
    d.finish();
}
