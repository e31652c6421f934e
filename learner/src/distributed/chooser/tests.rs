use super::*;

const A: CoreSplit = CoreSplit { learner_threads: 2, shares_ahead: 0 };
const B: CoreSplit = CoreSplit { learner_threads: 2, shares_ahead: 1 };
const C: CoreSplit = CoreSplit { learner_threads: 1, shares_ahead: 1 };

fn timed(split: CoreSplit, seconds: f64, updates: u64) -> Timed {
    Timed { split, seconds, updates }
}

#[test]
fn the_quickest_per_update_is_kept_unless_an_earlier_one_is_within_the_margin() {
    // 10, 9.8 and 8 ms per update.
    assert_eq!(choose(&[timed(A, 10.0, 1000), timed(B, 9.8, 1000), timed(C, 8.0, 1000)], 0.03), Some(C));
    // 10, 9.8 and 9.75: A is within 3% of 9.75 (10.04), so the earliest is kept.
    assert_eq!(choose(&[timed(A, 10.0, 1000), timed(B, 9.8, 1000), timed(C, 9.75, 1000)], 0.03), Some(A));
    // 10.1 is not: B (9.8) is the earliest within it.
    assert_eq!(choose(&[timed(A, 10.1, 1000), timed(B, 9.8, 1000), timed(C, 9.75, 1000)], 0.03), Some(B));
    // Per update, not per second: B's 4 s for 500 updates is 8 ms.
    assert_eq!(choose(&[timed(A, 5.0, 500), timed(B, 4.0, 500)], 0.0), Some(B));
    assert_eq!(choose(&[timed(A, 5.0, 500), timed(B, 4.0, 400)], 0.0), Some(A), "10 against 10 ms: the earlier");
    // A candidate that made no update is no candidate; none at all chooses nothing.
    assert_eq!(choose(&[timed(A, 1.0, 0), timed(B, 9.0, 100)], 0.03), Some(B));
    assert_eq!(choose(&[timed(A, 1.0, 0), timed(B, 1.0, 0)], 0.03), None);
}

/// A learner publishing every `round_s` seconds while its updates come at `rate(split)` per
/// second, with `burst` extra updates in the round after each switch (a backlog the actors
/// acted ahead); returns each split with the time it took over, until `end_s`.
fn drive(c: &mut SplitChooser, t0: Instant, rate: impl Fn(CoreSplit) -> f64, round_s: f64, burst: u64, end_s: f64) -> Vec<(f64, CoreSplit)> {
    let mut switches = vec![(0.0, c.current())];
    let (mut t, mut made, mut carry) = (0.0, 0.0, 0u64);
    while t < end_s {
        t += round_s;
        made += rate(c.current()) * round_s;
        let total = made as u64 + carry;
        if let Some(s) = c.at_publication(t0 + Duration::from_secs_f64(t), total, (t * 10.0) as u64, false) {
            switches.push((t, s));
            carry += burst;
        }
    }
    switches
}

#[test]
fn a_probe_times_every_candidate_there_and_back_and_keeps_the_quickest() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B, C], Duration::from_secs(1), Some(Duration::from_secs(20)), t0);
    assert_eq!(c.current(), A, "the first candidate first");
    // C makes 300 updates a second, B 220, A 200; the first round after a switch brings 1000
    // more, which no window may count.
    let rate = |s: CoreSplit| if s == C { 300.0 } else if s == B { 220.0 } else { 200.0 };
    let switches = drive(&mut c, t0, rate, 0.25, 1000, 15.0);
    let order: Vec<CoreSplit> = switches.iter().map(|s| s.1).collect();
    assert_eq!(order, [A, B, C, B, A, C], "A, B, C, then C again, B and A, then the chosen one");
    let p = &c.probes()[0];
    assert_eq!(p.chosen, C);
    assert_eq!(p.timed.iter().map(|t| t.split).collect::<Vec<_>>(), [A, B, C], "in preference order");
    for t in &p.timed {
        // Two windows of 1 s each (four rounds of 0.25 s), at the candidate's own rate: no burst.
        assert!((t.seconds - 2.0).abs() < 1e-9, "{t:?}");
        let per_s = t.updates as f64 / t.seconds;
        assert!((per_s - rate(t.split)).abs() <= 2.0, "{t:?}: {per_s} updates a second");
    }
    // The probe's timeline: settle 0.25, A 1 s; settle, B 1 s; settle, C 2 s (twice, no switch
    // between); settle, B; settle, A; then C.
    let at: Vec<f64> = switches.iter().map(|s| s.0).collect();
    assert_eq!(at, [0.0, 1.25, 2.5, 4.75, 6.0, 7.25]);
    assert!((p.at_s - 7.25).abs() < 1e-9 && p.at_episodes == 72);
    assert_eq!(c.current(), C);
}

#[test]
fn the_next_probe_starts_from_the_split_in_use_and_can_change_it() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B, C], Duration::from_secs(1), Some(Duration::from_secs(5)), t0);
    // Early on C is quickest; from 10 s on, A.
    let clock = std::cell::Cell::new(0.0f64);
    let switches = {
        let rate = |s: CoreSplit| {
            let late = clock.get() >= 10.0;
            match (s, late) {
                (s, false) if s == C => 300.0,
                (s, true) if s == A => 300.0,
                _ => 200.0,
            }
        };
        let mut switches = vec![(0.0, c.current())];
        let (mut t, mut made) = (0.0, 0.0);
        while t < 30.0 {
            t += 0.25;
            clock.set(t);
            made += rate(c.current()) * 0.25;
            if let Some(s) = c.at_publication(t0 + Duration::from_secs_f64(t), made as u64, 0, false) {
                switches.push((t, s));
            }
        }
        switches
    };
    let chosen: Vec<CoreSplit> = c.probes().iter().map(|p| p.chosen).collect();
    assert_eq!(chosen[0], C);
    assert!(chosen.len() >= 2 && *chosen.last().unwrap() == A, "{chosen:?}");
    // The second probe began 5 s after the first ended, timing C first, without settling.
    let first_end = c.probes()[0].at_s;
    let second: Vec<&(f64, CoreSplit)> = switches.iter().filter(|s| s.0 > first_end).collect();
    assert_eq!(second[0].1, A, "C timed in place, then A: {switches:?}");
    assert!((second[0].0 - (first_end + 5.0 + 1.0)).abs() < 0.26, "{switches:?}");
    // Time in each split adds up to the run's.
    let used: f64 = c.uses(t0 + Duration::from_secs(30)).iter().map(|u| u.seconds).sum();
    assert!((used - 30.0).abs() < 1e-6);
}

#[test]
fn candidates_within_the_margin_keep_the_first_and_one_probe_may_be_all() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B, C], Duration::from_secs(1), None, t0);
    let rate = |s: CoreSplit| if s == A { 200.0 } else { 204.0 };
    let switches = drive(&mut c, t0, rate, 0.25, 0, 60.0);
    assert_eq!(c.probes().len(), 1, "no second probe");
    assert_eq!(c.probes()[0].chosen, A, "2% quicker is within the margin");
    assert_eq!(switches.last().unwrap().1, A);
    assert_eq!(c.most_used(t0 + Duration::from_secs(60)), A);
}

#[test]
fn one_candidate_is_never_probed() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![B], Duration::from_secs(1), Some(Duration::from_secs(1)), t0);
    let switches = drive(&mut c, t0, |_| 100.0, 0.25, 0, 20.0);
    assert_eq!(switches, [(0.0, B)]);
    assert!(c.probes().is_empty());
    assert_eq!(c.uses(t0 + Duration::from_secs(20)), [Use { split: B, seconds: 20.0 }]);
}

#[test]
fn rounds_longer_than_the_window_time_one_round_each() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B], Duration::from_secs(1), None, t0);
    let switches = drive(&mut c, t0, |s| if s == B { 150.0 } else { 100.0 }, 3.0, 0, 40.0);
    // Settle 3, A 3; settle 3, B 3 + 3; settle 3, A 3; then B.
    assert_eq!(switches, [(0.0, A), (6.0, B), (15.0, A), (21.0, B)]);
    assert_eq!(c.probes()[0].timed, [timed(A, 6.0, 600), timed(B, 6.0, 900)]);
}

/// Publications every 0.25 s, at 200 updates a second in an undisturbed round and none in a
/// disturbed one; returns the switches.
fn drive_disturbed(c: &mut SplitChooser, t0: Instant, disturbed: impl Fn(f64) -> bool, end_s: f64) -> Vec<(f64, CoreSplit)> {
    let mut switches = vec![(0.0, c.current())];
    let (mut t, mut made) = (0.0, 0u64);
    while t < end_s {
        t += 0.25;
        let d = disturbed(t);
        made += if d { 0 } else { 50 };
        if let Some(s) = c.at_publication(t0 + Duration::from_secs_f64(t), made, 0, d) {
            switches.push((t, s));
        }
    }
    switches
}

#[test]
fn a_disturbed_round_is_left_out_of_the_window() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B], Duration::from_secs(1), None, t0);
    // The rounds ending at 0.5, 0.75 and 1.0 s are disturbed (an actor evaluating): A's window
    // counts the rounds after the settling one (0.25) but those: from 1.0 to 2.0.
    let switches = drive_disturbed(&mut c, t0, |t| t > 0.3 && t < 1.1, 20.0);
    assert_eq!(switches[1], (2.0, B), "{switches:?}");
    let p = &c.probes()[0];
    for t in &p.timed {
        assert_eq!((t.seconds, t.updates), (2.0, 400), "{t:?}: only undisturbed rounds, at 200 a second");
    }
}

#[test]
fn rounds_that_are_always_disturbed_are_timed_after_patience_runs_out() {
    let t0 = Instant::now();
    let mut c = SplitChooser::new(vec![A, B], Duration::from_secs(1), None, t0);
    let switches = drive_disturbed(&mut c, t0, |_| true, 200.0);
    // A's timing began at 0; from 10 s (PATIENCE windows) on its rounds count: 9.75 to 10.75.
    assert_eq!(switches[1], (10.75, B), "{switches:?}");
    assert_eq!(c.probes().len(), 1, "the probe ends");
    assert_eq!(c.probes()[0].chosen, A, "no update anywhere: the split in use is kept");
}
