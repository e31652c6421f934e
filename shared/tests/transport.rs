//! One-process tests of the transport: round trip, layout checks, weights, overflow.

mod common;

use std::time::{Duration, Instant};

use common::{meta, step, view, Domain, GOAL, SHAPE};
use iceoryx2::prelude::ZeroCopySend;
use navrl::protocol::validate::{Refusal, Refused};
use navrl::protocol::*;
use navrl::trajectory::{TrajectoryView, ViewRef};
use navrl::viewstore::view_hash;

/// Trajectory `k` with `steps` steps (the last terminal when `terminal`), ready to send.
fn filled(publisher: &TrajectoryPublisher, k: u64, steps: usize, terminal: bool) -> LoanedTrajectory {
    let mut t = publisher.loan().unwrap();
    t.set_goal_view(&view(k, GOAL), None).unwrap();
    t.push_state_view(&view(k, 0), None).unwrap();
    for i in 0..steps {
        t.push_step(step(k, i, terminal && i + 1 == steps)).unwrap();
        t.push_state_view(&view(k, i + 1), None).unwrap();
    }
    t
}

/// Sends trajectory `k` (see [`filled`]) as sequence number `seq`.
fn send(publisher: &TrajectoryPublisher, k: u64, steps: usize, terminal: bool, seq: u64) -> usize {
    filled(publisher, k, steps, terminal).send(meta(1, seq)).unwrap()
}

fn check(t: &ReceivedTrajectory, k: u64, steps: usize, terminal: bool, seq: u64) {
    assert_eq!(t.meta(), meta(1, seq));
    assert_eq!(t.len(), steps);
    let expected: Vec<_> = (0..steps).map(|i| step(k, i, terminal && i + 1 == steps)).collect();
    assert_eq!(t.steps(), &expected[..]);
    for i in 0..=steps {
        assert_eq!(t.state(i).bytes().unwrap(), &view(k, i)[..], "state view {i} of trajectory {k}");
    }
    assert_eq!(t.goal().bytes().unwrap(), &view(k, GOAL)[..]);
    assert_eq!(t.bootstraps(), !terminal);
}

#[test]
fn round_trip_two_loans_filled_step_by_step() {
    let d = Domain::new();
    let ch = d.channel(8);
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&learner, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&actor, &ch, 1, 2).unwrap();
        assert!(publisher.learner_connected());

        // Nothing yet: the wait blocks for the whole timeout.
        let start = Instant::now();
        assert_eq!(sub.wait(Duration::from_millis(100)).unwrap(), WaitOutcome::TimedOut);
        assert!(start.elapsed() >= Duration::from_millis(100));

        // Two loans held at once (one per environment copy), filled interleaved.
        let mut a = publisher.loan().unwrap();
        let mut b = publisher.loan().unwrap();
        assert!(matches!(publisher.loan(), Err(SendError::Loan { .. })), "only `envs` loans at once");
        a.push_state_view(&view(1, 0), None).unwrap();
        b.push_state_view(&view(2, 0), None).unwrap();
        for i in 0..4 {
            if i < 3 {
                a.push_step(step(1, i, false)).unwrap();
                a.push_state_view(&view(1, i + 1), None).unwrap();
            }
            b.push_step(step(2, i, i == 3)).unwrap();
            b.push_state_view_with(|slot| slot.copy_from_slice(&view(2, i + 1))).unwrap();
        }
        assert!(b.is_full() && !a.is_full() && a.len() == 3);
        b.set_goal_view(&view(2, GOAL), None).unwrap();
        a.set_goal_view(&view(1, GOAL), None).unwrap();
        assert_eq!(a.send(meta(1, 0)).unwrap(), 1);
        assert_eq!(b.send(meta(1, 1)).unwrap(), 1);

        assert_eq!(sub.wait(Duration::from_secs(5)).unwrap(), WaitOutcome::Ready);
        let first = sub.receive().unwrap().expect("first trajectory");
        let second = sub.receive().unwrap().expect("second trajectory");
        check(&first, 1, 3, false, 0);
        check(&second, 2, 4, true, 1);
        assert!(sub.receive().unwrap().is_none());
        assert_eq!(sub.dropped(), 0);
        // The notifications were consumed: the next wait times out again.
        assert_eq!(sub.wait(Duration::from_millis(20)).unwrap(), WaitOutcome::TimedOut);
    }
    d.finish();
}

#[test]
fn misuse_is_an_error_not_a_panic() {
    let d = Domain::new();
    {
        let node = create_node("actor-1", &d.config).unwrap();
        let publisher = TrajectoryPublisher::new(&node, &d.channel(4), 1, 1).unwrap();
        let mut t = publisher.loan().unwrap();
        assert!(matches!(t.push_step(step(0, 0, false)), Err(SendError::OutOfOrder { .. })));
        assert!(matches!(t.push_state_view(&[0; 3], None), Err(SendError::Length { found: 3, expected: 42, .. })));
        t.push_state_view(&view(0, 0), None).unwrap();
        assert!(matches!(t.push_state_view(&view(0, 1), None), Err(SendError::OutOfOrder { .. })));
        for i in 0..SHAPE.max_steps {
            t.push_step(step(0, i, false)).unwrap();
            t.push_state_view(&view(0, i + 1), None).unwrap();
        }
        let e = t.push_step(step(0, 9, false)).unwrap_err();
        assert!(e.to_string().contains("trajectories"), "{e}");
        let e = publisher.loan().map(|_| ()).unwrap_err();
        assert!(matches!(e, SendError::Loan { .. }), "{e}");
        assert!(matches!(t.send(meta(2, 0)), Err(SendError::WrongActor { meta: 2, publisher: 1, .. })));
        let t = publisher.loan().unwrap(); // the refused trajectory was returned
        let e = t.send(meta(1, 0)).unwrap_err();
        assert!(matches!(e, SendError::Incomplete { steps: 0, states: 0, goal: false, .. }), "{e}");
    }
    d.finish();
}

#[test]
fn foreign_headers_are_refused_with_a_clear_error() {
    let d = Domain::new();
    let ch = d.channel(8);
    {
        let node = create_node("learner", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&node, &ch).unwrap();
        let raw = trajectory_service(&node, &ch).unwrap();
        let len = SHAPE.payload_len().unwrap();
        let raw = raw.publisher_builder().initial_max_slice_len(len).create().unwrap();
        let good = TrajectoryPublisher::new(&node, &ch, 1, 1).unwrap();
        send(&good, 7, 2, false, 0);
        let template = *sub.receive().unwrap().unwrap().header();

        let bad = |f: fn(&mut TrajectoryHeader)| {
            let mut s = raw.loan_slice_uninit(len).unwrap();
            let mut h = template;
            f(&mut h);
            *s.user_header_mut() = h;
            s.write_from_fn(|_| 0).send().unwrap();
        };
        bad(|h| h.layout_version = 99);
        bad(|h| h.step_record_size = 16);
        bad(|h| h.magic = 0);
        bad(|h| h.steps = 1000);
        bad(|h| h.width = 8);
        bad(|h| h.header_size = 64);
        bad(|_| {}); // a good header, but the payload's view slots are all zero
        let mut errors = Vec::new();
        while errors.len() < 7 {
            match sub.receive() {
                Err(ReceiveError::Refused { service, refused, layout: Some(source) }) => {
                    assert_eq!(service, format!("navrl/{}/trajectories", d.run_id));
                    assert_eq!(refused, Refused { actor_id: 1, reason: Refusal::Layout });
                    errors.push(source);
                }
                other => panic!("expected a layout error, got {:?}", other.map(|t| t.map(|t| *t.header()))),
            }
        }
        assert_eq!(errors[0], LayoutError::Version { found: 99, expected: LAYOUT_VERSION });
        assert_eq!(errors[1], LayoutError::RecordSize { found: 16, expected: 20 });
        assert!(matches!(errors[2], LayoutError::Magic { found: 0, .. }));
        assert_eq!(errors[3], LayoutError::Steps { steps: 1000, max_steps: 4 });
        assert_eq!(errors[4], LayoutError::Shape { found: (4, 6, 8), expected: (4, 6, 7) });
        assert_eq!(errors[5], LayoutError::HeaderSize { found: 64, expected: 72 });
        assert_eq!(errors[6], LayoutError::EmptyView { slot: 0, flags: 0 });
        let refused = Refused { actor_id: 1, reason: Refusal::Layout };
        let msg = ReceiveError::Refused { service: "s".into(), refused, layout: Some(errors[0].clone()) }.to_string();
        assert_eq!(msg, format!("on \"s\": trajectory of actor 1 refused: layout (layout version 99, this binary speaks {LAYOUT_VERSION})"));

        // The refused samples were released; good ones still flow.
        send(&good, 8, 1, true, 1);
        check(&sub.receive().unwrap().unwrap(), 8, 1, true, 1);
    }
    d.finish();
}

/// Same type name and size as a header of another protocol version would have.
#[derive(Debug, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("navrl::TrajectoryHeader/v0")]
struct OldHeader {
    magic: u32,
}

#[test]
fn opening_with_another_layout_or_type_names_the_service() {
    let d = Domain::new();
    let ch = d.channel(8);
    {
        let node = create_node("learner", &d.config).unwrap();
        let _sub = TrajectorySubscriber::new(&node, &ch).unwrap();
        let other = TrajectoryChannel { shape: TrajectoryShape { max_steps: 5, ..SHAPE }, ..ch.clone() };
        let e = TrajectoryPublisher::new(&node, &other, 1, 1).map(|_| ()).unwrap_err();
        assert!(matches!(e, OpenError::IncompatibleLayout { .. }), "{e}");
        assert!(e.to_string().contains(&format!("navrl/{}/trajectories", d.run_id)), "{e}");
        let e = TrajectoryPublisher::new(&node, &TrajectoryChannel { inbox: 9, ..ch.clone() }, 1, 1).map(|_| ()).unwrap_err();
        assert!(matches!(e, OpenError::PubSub { .. }), "a bigger inbox than the creator's: {e}");

        let weights = WeightsChannel { run_id: d.run_id.clone(), max_actors: 4, len: 10 };
        let _publisher = WeightsPublisher::new(&node, &weights).unwrap();
        let e = WeightsSubscriber::new(&node, &WeightsChannel { len: 11, ..weights }).map(|_| ()).unwrap_err();
        assert!(matches!(e, OpenError::IncompatibleLayout { .. }), "{e}");

        let old = create_node("old-binary", &d.config).unwrap();
        let name = format!("navrl/{}-old/trajectories", d.run_id);
        let _old = old
            .service_builder(&name.as_str().try_into().unwrap())
            .publish_subscribe::<[u8]>()
            .user_header::<OldHeader>()
            .create()
            .unwrap();
        let e = TrajectorySubscriber::new(&node, &TrajectoryChannel { run_id: format!("{}-old", d.run_id), ..ch })
            .map(|_| ())
            .unwrap_err();
        assert!(matches!(e, OpenError::IncompatibleTypes { ref service } if *service == name), "{e}");
        assert!(e.to_string().contains("incompatible message types"), "{e}");
        let bad = TrajectoryChannel { run_id: "a/b".into(), ..d.channel(8) };
        assert!(matches!(TrajectorySubscriber::new(&node, &bad).map(|_| ()), Err(OpenError::InvalidSetting { .. })));
        let empty = TrajectoryChannel { shape: TrajectoryShape { width: 0, ..SHAPE }, ..d.channel(8) };
        assert!(matches!(TrajectorySubscriber::new(&node, &empty).map(|_| ()), Err(OpenError::InvalidSetting { .. })));
    }
    d.finish();
}

#[test]
fn a_quiet_send_is_delivered_but_wakes_the_learner_only_on_notify() {
    let d = Domain::new();
    let ch = d.channel(8);
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&learner, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&actor, &ch, 1, 2).unwrap();
        for seq in 0..2 {
            assert_eq!(filled(&publisher, seq, 1, true).send_quiet(meta(1, seq)).unwrap(), 1);
        }
        assert_eq!(sub.take_wakeups().unwrap(), 0, "no wake-up per trajectory");
        publisher.notify().unwrap();
        assert!(sub.take_wakeups().unwrap() >= 1, "one wake-up for both");
        assert_eq!(sub.wait(Duration::from_secs(5)).unwrap(), WaitOutcome::Ready, "both are waiting");
        check(&sub.receive().unwrap().unwrap(), 0, 1, true, 0);
        check(&sub.receive().unwrap().unwrap(), 1, 1, true, 1);
        assert!(sub.receive().unwrap().is_none());
    }
    d.finish();
}

#[test]
fn weights_written_from_a_var_store_in_place() {
    let d = Domain::new();
    let mut cfg = navrl::config::Config::default_config().model;
    (cfg.conv_channels, cfg.conv_kernels, cfg.conv_strides) = (vec![4], vec![4], vec![2]);
    (cfg.embedding_size, cfg.hidden_size, cfg.downsample) = (8, 8, 1);
    let model = navrl::model::Model::new(&cfg, 12, 16, tch::Device::Cpu);
    let flat = navrl::model::weights::to_flat(&model.vs);
    let ch = WeightsChannel { run_id: d.run_id.clone(), max_actors: 4, len: flat.len() };
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut publisher = WeightsPublisher::new(&learner, &ch).unwrap();
        let mut sub = WeightsSubscriber::new(&actor, &ch).unwrap();
        let share = navrl::protocol::Share { trajectories: 3, ahead: 2 };
        publisher.publish_vars(&model.vs, 7, 70, share).unwrap();
        let w = sub.latest().unwrap().expect("weights");
        assert_eq!((w.version(), w.episodes(), w.share()), (7, 70, share), "the header carries the round's share and the shares ahead");
        assert_eq!(w.share().allowance(), 9, "3 trajectories and 2 shares more");
        assert_eq!(w.as_slice(), &flat[..]);
        drop(w);
        let bigger = navrl::model::Model::new(&navrl::config::ModelConfig { hidden_size: 9, ..cfg.clone() }, 12, 16, tch::Device::Cpu);
        let e = publisher.publish_vars(&bigger.vs, 8, 80, share).unwrap_err();
        assert!(matches!(e, SendError::Length { expected, .. } if expected == flat.len()), "{e}");
    }
    d.finish();
}

#[test]
fn weights_latest_and_late_joiner() {
    let d = Domain::new();
    let ch = WeightsChannel { run_id: d.run_id.clone(), max_actors: 4, len: 1000 };
    let weights = |v: u64| -> Vec<f32> { (0..1000).map(|i| (v * 1000 + i) as f32).collect() };
    const TWO: navrl::protocol::Share = navrl::protocol::Share { trajectories: 2, ahead: 0 };
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut publisher = WeightsPublisher::new(&learner, &ch).unwrap();
        let mut early = WeightsSubscriber::new(&actor, &ch).unwrap();
        assert!(early.latest().unwrap().is_none());
        for v in 1..=3 {
            publisher.publish(&weights(v), v, 10 * v, TWO).unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
        let w = early.latest().unwrap().expect("weights");
        let age = Duration::from_nanos(w.age_ns());
        assert!(age >= Duration::from_millis(20) && age < Duration::from_secs(10), "the age counts from the publication: {age:?}");
        assert_eq!((w.version(), w.episodes()), (3, 30), "older versions are skipped");
        assert_eq!(w.as_slice(), &weights(3)[..]);

        let mut late = WeightsSubscriber::new(&actor, &ch).unwrap();
        publisher.update_connections().unwrap();
        let l = late.latest().unwrap().expect("the late joiner gets the newest weights");
        assert_eq!((l.version(), l.episodes()), (3, 30));
        assert_eq!(l.as_slice(), &weights(3)[..]);
        drop(l);
        assert!(late.latest().unwrap().is_none(), "nothing new");

        // An actor may keep the sample it is loading while asking for newer ones.
        publisher.publish(&weights(4), 4, 40, TWO).unwrap();
        publisher.publish(&weights(5), 5, 50, TWO).unwrap();
        let w5 = early.latest().unwrap().unwrap();
        assert_eq!(w5.version(), 5);
        drop(w);
        publisher.publish(&weights(6), 6, 60, TWO).unwrap();
        assert_eq!(early.latest().unwrap().unwrap().version(), 6);
        assert_eq!(w5.as_slice()[0], 5000.0, "a held sample is not overwritten");

        let e = publisher.publish(&[0.0; 3], 7, 70, TWO).unwrap_err();
        assert!(matches!(e, SendError::Length { found: 3, expected: 1000, .. }), "{e}");
    }
    d.finish();
}

#[test]
fn full_inbox_never_blocks_and_keeps_the_newest() {
    let d = Domain::new();
    let ch = d.channel(4);
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&learner, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&actor, &ch, 1, 1).unwrap();
        send(&publisher, 0, 1, false, 0);
        assert!(sub.receive().unwrap().is_some());

        let start = Instant::now();
        for seq in 1..=100 {
            send(&publisher, seq, 2, false, seq);
        }
        let elapsed = start.elapsed();
        assert!(elapsed < Duration::from_secs(2), "100 sends into a full inbox took {elapsed:?}");
        let mut seqs = Vec::new();
        while let Some(t) = sub.receive().unwrap() {
            check(&t, t.meta().seq, 2, false, t.meta().seq);
            seqs.push(t.meta().seq);
        }
        assert_eq!(seqs, vec![97, 98, 99, 100], "safe overflow keeps the newest");
        assert_eq!(sub.dropped(), 96);

        // A learner that went away blocks nobody either.
        drop(sub);
        let start = Instant::now();
        for seq in 101..=110 {
            assert_eq!(send(&publisher, seq, 1, false, seq), 0, "nobody receives");
        }
        assert!(start.elapsed() < Duration::from_secs(2));
        assert!(!publisher.learner_connected());
    }
    d.finish();
}

#[test]
fn header_type_names_track_the_layout_version() {
    use iceoryx2::prelude::ZeroCopySend as Z;
    let suffix = format!("/v{LAYOUT_VERSION}");
    assert!(unsafe { <TrajectoryHeader as Z>::type_name() }.ends_with(&suffix));
    assert!(unsafe { <WeightsHeader as Z>::type_name() }.ends_with(&suffix));
    assert!(unsafe { <HeldViewsHeader as Z>::type_name() }.ends_with(&suffix));
    assert_eq!(trajectory_payload_len(20, 256, 691), Some(22 * 16 + 20 * 20 + 22 * 256 * 691));
    assert_eq!(trajectory_payload_len(0, 1, 1), None);
    assert_eq!(trajectory_payload_len(usize::MAX, 2, 2), None);
}

/// Sends trajectory `k` with its views' hashes, as an actor does.
fn send_hashed(publisher: &TrajectoryPublisher, k: u64, steps: usize, seq: u64) {
    let mut t = publisher.loan().unwrap();
    t.set_goal_view(&view(k, GOAL), Some(view_hash(&view(k, GOAL)))).unwrap();
    t.push_state_view(&view(k, 0), Some(view_hash(&view(k, 0)))).unwrap();
    for i in 0..steps {
        t.push_step(step(k, i, false)).unwrap();
        t.push_state_view(&view(k, i + 1), Some(view_hash(&view(k, i + 1)))).unwrap();
    }
    t.send(meta(1, seq)).unwrap();
}

#[test]
fn views_the_learner_holds_travel_as_hashes_only() {
    let d = Domain::new();
    let ch = TrajectoryChannel { held_views: 8, ..d.channel(8) };
    {
        let learner = create_node("learner", &d.config).unwrap();
        let actor = create_node("actor-1", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&learner, &ch).unwrap();
        let mut held = HeldViewsPublisher::new(&learner, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&actor, &ch, 1, 1).unwrap();

        // Nothing announced yet: every view goes in full, hash and pixels.
        send_hashed(&publisher, 3, 2, 0);
        check(&sub.receive().unwrap().unwrap(), 3, 2, false, 0);
        assert_eq!(publisher.view_counts(), (4, 0));

        held.publish(&[view_hash(&view(3, 0)), view_hash(&view(3, GOAL))]).unwrap();
        send_hashed(&publisher, 3, 2, 1);
        assert_eq!(publisher.held_views(), 2, "the loan took in the list");
        let t = sub.receive().unwrap().unwrap();
        assert_eq!(t.goal(), ViewRef::Held(view_hash(&view(3, GOAL))));
        assert_eq!(t.state(0), ViewRef::Held(view_hash(&view(3, 0))));
        for i in 1..=2 {
            assert_eq!(t.state(i), ViewRef::Bytes(&view(3, i)[..]), "state {i} is not held: sent in full");
        }
        assert_eq!(publisher.view_counts(), (4 + 2, 2));
        drop(t);

        // A late joiner gets the newest list from the service's history.
        let late_node = create_node("actor-2", &d.config).unwrap();
        let late = TrajectoryPublisher::new(&late_node, &ch, 1, 1).unwrap();
        held.update_connections().unwrap();
        drop(late.loan().unwrap());
        assert_eq!(late.held_views(), 2);

        // A view given without a hash (a renderer writing in place) always goes in full.
        let mut t = publisher.loan().unwrap();
        t.set_goal_view(&view(3, GOAL), None).unwrap();
        t.push_state_view_with(|s| s.copy_from_slice(&view(3, 0))).unwrap();
        t.push_step(step(3, 0, false)).unwrap();
        t.push_state_view(&view(3, 1), None).unwrap();
        t.send(meta(1, 2)).unwrap();
        check(&sub.receive().unwrap().unwrap(), 3, 1, false, 2);
        assert!(matches!(held.publish(&[0; 9]), Err(SendError::Length { found: 9, expected: 8, .. })), "no more than held_views");
    }
    d.finish();
}

#[test]
fn without_held_views_every_view_goes_in_full() {
    let d = Domain::new();
    let ch = d.channel(8);
    {
        let node = create_node("learner", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&node, &ch).unwrap();
        let publisher = TrajectoryPublisher::new(&node, &ch, 1, 1).unwrap();
        assert!(HeldViewsPublisher::new(&node, &ch).is_err(), "held_views 0: no list to publish");
        send_hashed(&publisher, 5, 3, 0);
        check(&sub.receive().unwrap().unwrap(), 5, 3, false, 0);
        assert_eq!((publisher.held_views(), publisher.view_counts()), (0, (5, 0)));
    }
    d.finish();
}

extern "C" fn on_sigusr1(_: libc::c_int) {}

#[test]
fn a_signal_interrupts_the_wait() {
    let d = Domain::new();
    {
        let node = create_node("learner", &d.config).unwrap();
        let mut sub = TrajectorySubscriber::new(&node, &d.channel(4)).unwrap();
        // SAFETY: installs a handler that does nothing, without SA_RESTART, as an application
        // that owns SIGINT/SIGTERM would; then signals only this thread.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_sigusr1 as extern "C" fn(libc::c_int) as usize;
            assert_eq!(libc::sigaction(libc::SIGUSR1, &action, std::ptr::null_mut()), 0);
        }
        let waiter = unsafe { libc::pthread_self() } as usize;
        let signaller = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(200));
            unsafe { libc::pthread_kill(waiter as libc::pthread_t, libc::SIGUSR1) };
        });
        let start = Instant::now();
        let outcome = sub.wait(Duration::from_secs(10)).unwrap();
        signaller.join().unwrap();
        assert_eq!(outcome, WaitOutcome::Interrupted);
        assert!(start.elapsed() < Duration::from_secs(5));
    }
    d.finish();
}
