//! The world node's checkpoints, deadlines and drain.

use super::*;
use crate::snapshot::Outcome;

fn world() -> WorldNode {
    let sc = WorldScenario {
        navigators: 2,
        predators: 1,
        missions: 500,
        ..WorldScenario::default()
    };
    WorldNode::new(sc, 7)
}

/// Two navigators and a predator, 5 missions, the start barrier's deadline `startup_s`.
fn starting_world(startup_s: f64) -> WorldNode {
    let mut sc = WorldScenario {
        navigators: 2,
        predators: 1,
        missions: 5,
        ..WorldScenario::default()
    };
    sc.runtime.startup_s = startup_s;
    WorldNode::new(sc, 7)
}

#[test]
fn frames_it_drops_do_not_reset_the_deadline_and_it_names_whom_it_waits_for() {
    let mut w = starting_world(0.3);
    let mut out = Outbox::default();
    let hello = |i: u32| {
        let h = Header::new(7, i, Kind::Hello as u16, 0, 0);
        frame(
            h,
            &messages::Hello {
                role: 0,
                pid: 1,
                setting_up: 0,
            },
        )
    };
    w.on_frame(Topic::Act(0), &hello(0), &mut out);
    w.on_frame(Topic::Act(2), &hello(2), &mut out);
    // navigator-1 never says hello; a stream of dropped frames meanwhile (navigator-0's
    // hello replayed on navigator-1's service, a stale report)
    let t0 = std::time::Instant::now();
    let err = loop {
        w.on_frame(Topic::Act(1), &hello(0), &mut out);
        let stale = Header::new(7, 0, Kind::Report as u16, 9, 0);
        w.on_frame(
            Topic::Reports,
            &frame(stale, &messages::Report::default()),
            &mut out,
        );
        if let Err(e) = w.on_idle(Duration::ZERO, &mut out) {
            break e;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "no deadline");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(t0.elapsed() >= Duration::from_millis(300), "{err}");
    assert!(err.ends_with("waiting for navigator-1"), "{err}");
    assert!(w.admission.rejected.total() > 10);
}

/// A barrier with startup_s = 0.3 and navigator-1 never ready, while `noise` is sent at every
/// tick: the deadline's message, or None if it did not fire in 1.5 s.
fn barrier_with(noise: impl Fn(&mut WorldNode, u64, &mut Outbox)) -> Option<String> {
    let mut w = starting_world(0.3);
    let mut out = Outbox::default();
    w.start(&mut out);
    let t0 = std::time::Instant::now();
    let mut tick = 0;
    while t0.elapsed() < Duration::from_millis(1500) {
        tick += 1;
        noise(&mut w, tick, &mut out);
        if let Err(e) = w.on_idle(Duration::ZERO, &mut out) {
            assert!(t0.elapsed() >= Duration::from_millis(300), "{e}");
            return Some(e);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn hello_of(i: u32, setting_up: u64) -> Vec<u8> {
    frame(
        Header::new(7, i, Kind::Hello as u16, 0, 0),
        &messages::Hello {
            role: (i == 2) as u8,
            pid: 1,
            setting_up,
        },
    )
}

#[test]
fn a_repeated_or_replayed_hello_does_not_hold_the_barrier_open() {
    // navigator-0 and predator-0 repeat their genuine hellos, each on its own service, as
    // agents do until their first observation (and as a replay of a captured one would):
    // before, every one reset the deadline and the run waited for ever
    let err = barrier_with(|w, _, out| {
        w.on_frame(Topic::Act(0), &hello_of(0, 0), out);
        w.on_frame(Topic::Act(2), &hello_of(2, 0), out);
    })
    .expect("the barrier's deadline fires");
    assert!(err.ends_with("waiting for navigator-1"), "{err}");
    // so does a replayed sign of life: the same count again is nothing new
    let err = barrier_with(|w, _, out| {
        w.on_frame(Topic::Act(0), &hello_of(0, 0), out);
        w.on_frame(Topic::Act(2), &hello_of(2, 0), out);
        w.on_frame(Topic::Act(1), &hello_of(1, 1), out);
    })
    .expect("the barrier's deadline fires");
    assert!(
        err.ends_with("waiting for navigator-1 (still setting up: 1 sign of life)"),
        "{err}"
    );
}

#[test]
fn an_agent_still_setting_up_keeps_the_barrier_open_with_a_growing_count() {
    // a sign of life every 50 ms (ten ticks), each count larger: alive past startup_s
    let r = barrier_with(|w, tick, out| {
        w.on_frame(Topic::Act(0), &hello_of(0, 0), out);
        w.on_frame(Topic::Act(2), &hello_of(2, 0), out);
        if tick % 10 == 0 {
            w.on_frame(Topic::Act(1), &hello_of(1, tick / 10), out);
        }
    });
    assert_eq!(r, None);
    // a sign of life never completes the barrier; the ready hello does
    let mut w = starting_world(30.0);
    let mut out = Outbox::default();
    for i in [0, 2] {
        w.on_frame(Topic::Act(i), &hello_of(i, 0), &mut out);
    }
    w.on_frame(Topic::Act(1), &hello_of(1, 5), &mut out);
    assert_eq!(w.state, State::Hello);
    w.on_frame(Topic::Act(1), &hello_of(1, 0), &mut out);
    assert_ne!(w.state, State::Hello);
}

#[test]
fn after_the_shutdown_the_world_waits_for_every_bye() {
    let mut w = world();
    let mut out = Outbox::default();
    let bye = |i: u32| frame(Header::new(7, i, Kind::Control as u16, 0, 0), &Control::Bye);
    w.on_frame(Topic::Act(0), &bye(0), &mut out);
    assert_eq!(w.admission.rejected.total(), 1, "a bye before the shutdown");
    w.state = State::Draining;
    w.progressed = memas_bus::awake::AwakeInstant::now();
    w.on_frame(Topic::Act(0), &bye(0), &mut out);
    w.on_frame(Topic::Act(1), &bye(1), &mut out);
    assert!(!w.done());
    assert_eq!(w.waiting_for(), ["predator-0"]);
    assert_eq!(w.on_idle(Duration::ZERO, &mut out), Ok(()));
    w.on_frame(Topic::Act(2), &bye(2), &mut out);
    assert!(w.done());
    // an agent answers every repeat of the shutdown: a second bye, or one after the
    // last, is not a rejection
    w.on_frame(Topic::Act(1), &bye(1), &mut out);
    assert_eq!(w.admission.rejected.total(), 1);
    // a lost bye ends the wait after DRAIN
    let mut w = world();
    w.state = State::Draining;
    w.progressed = memas_bus::awake::AwakeInstant::now() - DRAIN - Duration::from_millis(1);
    assert_eq!(w.on_idle(Duration::ZERO, &mut out), Ok(()));
    assert!(w.done());
}

/// Mission `m`'s results and checked/hit predictions as the world would hold them (made up,
/// different for each mission).
fn end_mission(w: &mut WorldNode) {
    let m = w.results.len();
    let r = |i: usize| NavigatorResult {
        outcome: Outcome::ALL[(m + i) % Outcome::ALL.len()],
        steps: (m % 30) as u32,
        start_distance: i as i32,
    };
    w.results.push(vec![r(0), r(1)]);
    w.moves.push(vec![(m as u64, 1), (2, m as u64 / 2)]);
    w.mission_index = w.results.len() as u64;
}

#[test]
fn a_world_checkpoint_restores_and_a_corrupt_one_is_refused() {
    let dir = std::env::temp_dir().join(format!("memas-wckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut w = world().with_checkpoints(dir.clone(), 100);
    for _ in 0..200 {
        end_mission(&mut w);
    }
    w.refused = 3;
    w.loop_clock.0 = Some(std::time::Instant::now() - Duration::from_secs(2));
    w.checkpoint();
    assert!(w.fatal.is_none(), "{:?}", w.fatal);
    let path = memas_bus::files::checkpoint_path(&dir, "world", 200);
    let good = std::fs::read(&path).unwrap();
    let restorable = || world().with_checkpoints(dir.clone(), 100);
    let r = restorable().restore(&good).unwrap();
    assert_eq!(
        (r.mission_index, r.refused, r.restored_at),
        (200, 3, Some(200))
    );
    assert_eq!((&r.results, &r.moves), (&w.results, &w.moves));
    // the step loop's seconds go on from the checkpoint's, as agent_steps does
    assert!(r.loop_s() >= 2.0, "{}", r.loop_s());
    let mut bad = good.clone();
    let k = bad.len() - 3;
    bad[k] ^= 0x20;
    let e = restorable().restore(&bad).err().unwrap();
    assert!(e.contains("checksum"), "{e}");
    let e = restorable().restore(&good[..good.len() / 2]).err().unwrap();
    assert!(e.contains("truncated"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_digest_log_is_appended_per_checkpoint_and_a_restore_goes_on_from_its_own_part() {
    // the run's digest log grows by the bytes since the last checkpoint (not the whole log
    // again: issue 17); a restore takes the checkpoint's part of it, cut to it, and the
    // digest goes on as if the run had never stopped
    let dir = std::env::temp_dir().join(format!("memas-wdlog-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let log = dir.join(DIGEST_LOG);
    let mut never = world().with_checkpoints(dir.clone(), 100);
    let mut w = world().with_checkpoints(dir.clone(), 100);
    for bytes in [&b"first"[..], &b"second"[..]] {
        for x in [&mut never, &mut w] {
            x.digest.absorb_bytes(b"t", bytes);
        }
        (0..100).for_each(|_| end_mission(&mut w));
        w.checkpoint();
        assert!(w.fatal.is_none(), "{:?}", w.fatal);
    }
    let whole = std::fs::read(&log).unwrap();
    let first = whole.len();
    // a third checkpoint's bytes, of a run that then crashed and restarts from mission 200
    w.digest.absorb_bytes(b"t", b"third");
    (0..100).for_each(|_| end_mission(&mut w));
    w.checkpoint();
    assert!(std::fs::read(&log).unwrap().len() > first);
    let at200 = std::fs::read(memas_bus::files::checkpoint_path(&dir, "world", 200)).unwrap();
    let mut r = world()
        .with_checkpoints(dir.clone(), 100)
        .restore(&at200)
        .unwrap();
    assert_eq!(
        std::fs::read(&log).unwrap(),
        whole,
        "cut back to the checkpoint's part"
    );
    for x in [&mut never, &mut r] {
        x.digest.absorb_bytes(b"t", b"after");
    }
    assert_eq!(
        r.digest.clone().finish_hex(),
        never.digest.clone().finish_hex()
    );
    // a log that is not this run's is refused, naming the file
    std::fs::write(
        &log,
        b"another run's bytes, as long as this one's or longer",
    )
    .unwrap();
    let e = world()
        .with_checkpoints(dir.clone(), 100)
        .restore(&at200)
        .err()
        .unwrap();
    assert!(
        e.contains(DIGEST_LOG) && e.contains("not this run's"),
        "{e}"
    );
    std::fs::remove_file(&log).unwrap();
    let e = world()
        .with_checkpoints(dir.clone(), 100)
        .restore(&at200)
        .err()
        .unwrap();
    assert!(e.contains(DIGEST_LOG), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_results_log_grows_by_each_checkpoints_missions_and_a_restore_takes_its_part() {
    // the checkpoints hold no results (their size does not grow with the run: issue 17); the
    // results log grows by the missions since the last checkpoint, and a restore reads the
    // checkpoint's part of it, cut to it
    let dir = std::env::temp_dir().join(format!("memas-wrlog-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let log = dir.join(RESULTS_LOG);
    let ckpt = |m| memas_bus::files::checkpoint_path(&dir, "world", m);
    let mut w = world().with_checkpoints(dir.clone(), 100);
    let mut sizes = Vec::new();
    for _ in 0..3 {
        (0..100).for_each(|_| end_mission(&mut w));
        w.checkpoint();
        assert!(w.fatal.is_none(), "{:?}", w.fatal);
        let ck = std::fs::metadata(ckpt(w.mission_index)).unwrap().len();
        sizes.push((std::fs::metadata(&log).unwrap().len(), ck));
    }
    let (first, second, third) = (sizes[0].0, sizes[1].0 - sizes[0].0, sizes[2].0 - sizes[1].0);
    assert!(first > 100 * 20, "{sizes:?}");
    assert_eq!(
        (first, second),
        (second, third),
        "a mission's record is the same size"
    );
    assert!(sizes.iter().all(|s| s.1 == sizes[0].1), "{sizes:?}");
    let at200 = std::fs::read(ckpt(200)).unwrap();
    let restore = || world().with_checkpoints(dir.clone(), 100).restore(&at200);
    let mut r = restore().unwrap();
    assert_eq!(r.results[..], w.results[..200]);
    assert_eq!(r.moves[..], w.moves[..200]);
    assert_eq!(
        std::fs::metadata(&log).unwrap().len(),
        sizes[1].0,
        "cut to mission 200"
    );
    // it goes on appending where the checkpoint left it
    (0..100).for_each(|_| end_mission(&mut r));
    r.checkpoint();
    assert!(r.fatal.is_none(), "{:?}", r.fatal);
    assert_eq!(std::fs::metadata(&log).unwrap().len(), sizes[2].0);
    let r = world()
        .with_checkpoints(dir.clone(), 100)
        .restore(&std::fs::read(ckpt(300)).unwrap())
        .unwrap();
    assert_eq!((&r.results, &r.moves), (&w.results, &w.moves));
    // another run's log (or none) is refused, naming the file
    let mut other = std::fs::read(&log).unwrap();
    other[60] ^= 1;
    std::fs::write(&log, &other).unwrap();
    let e = restore().err().unwrap();
    assert!(
        e.contains(RESULTS_LOG) && e.contains("not this run's"),
        "{e}"
    );
    std::fs::remove_file(&log).unwrap();
    let e = restore().err().unwrap();
    assert!(e.contains(RESULTS_LOG), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_snapshot_goes_to_navigators_and_external_predators_only() {
    let mut sc = WorldScenario {
        navigators: 2,
        predators: 2,
        snapshot_in_obs: true,
        ..WorldScenario::default()
    };
    assert!(sc.snapshot_for(0) && sc.snapshot_for(1));
    // our predators never read it
    assert!(!sc.snapshot_for(2) && !sc.snapshot_for(3));
    sc.external.predators = vec!["".into(), "python3 my_predator.py".into()];
    assert!(!sc.snapshot_for(2) && sc.snapshot_for(3));
    sc.snapshot_in_obs = false;
    assert!(!sc.snapshot_for(0) && !sc.snapshot_for(3));
    // the observations of the first steps: the navigators' and predator 3's carry it
    sc.snapshot_in_obs = true;
    let mut w = WorldNode::new(sc, 7);
    let mut out = Outbox::default();
    for i in 0..4 {
        w.on_frame(Topic::Act(i), &hello_of(i, 0), &mut out);
    }
    let mut seen = [false; 4];
    for _ in 0..20 {
        for (t, f) in out.take() {
            let Topic::Obs(i) = t else { continue };
            let (h, o) = memas_bus::decode::<messages::Obs>(&f).unwrap();
            assert_eq!(o.snapshot.is_some(), i < 2 || i == 3, "agent {i}");
            seen[i as usize] = true;
            if o.active {
                let action = o.valid.trailing_zeros() as u8;
                let act = Header::new(7, i, Kind::Act as u16, h.mission, h.step);
                let mut more = Outbox::default();
                w.on_frame(
                    Topic::Act(i),
                    &frame(act, &messages::Act { action }),
                    &mut more,
                );
                for (t, f) in more.take() {
                    out.send(t, f);
                }
            }
        }
    }
    assert_eq!(seen, [true; 4], "every agent observed");
}
