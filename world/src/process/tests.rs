//! The world node's checkpoints, deadlines and drain.

use super::*;

fn world() -> WorldNode {
    let sc = WorldScenario {
        navigators: 2,
        predators: 1,
        missions: 500,
        ..WorldScenario::default()
    };
    WorldNode::new(sc, 7)
}

#[test]
fn frames_it_drops_do_not_reset_the_deadline_and_it_names_whom_it_waits_for() {
    let mut sc = WorldScenario {
        navigators: 2,
        predators: 1,
        missions: 5,
        ..WorldScenario::default()
    };
    sc.runtime.startup_s = 0.3;
    let mut w = WorldNode::new(sc, 7);
    let mut out = Outbox::default();
    let hello = |i: u32| {
        let h = Header::new(7, i, Kind::Hello as u16, 0, 0);
        frame(h, &messages::Hello { role: 0, pid: 1 })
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

#[test]
fn after_the_shutdown_the_world_waits_for_every_bye() {
    let mut w = world();
    let mut out = Outbox::default();
    let bye = |i: u32| frame(Header::new(7, i, Kind::Control as u16, 0, 0), &Control::Bye);
    w.on_frame(Topic::Act(0), &bye(0), &mut out);
    assert_eq!(w.admission.rejected.total(), 1, "a bye before the shutdown");
    w.state = State::Draining;
    w.progressed = memas_bus::awake::Instant::now();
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
    w.progressed = memas_bus::awake::Instant::now() - DRAIN - Duration::from_millis(1);
    assert_eq!(w.on_idle(Duration::ZERO, &mut out), Ok(()));
    assert!(w.done());
}

#[test]
fn a_world_checkpoint_restores_and_a_corrupt_one_is_refused() {
    let dir = std::env::temp_dir().join(format!("memas-wckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut w = world().with_checkpoints(dir.clone(), 100);
    w.mission_index = 200;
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
    for (m, bytes) in [(100, &b"first"[..]), (200, &b"second"[..])] {
        for x in [&mut never, &mut w] {
            x.digest.absorb_bytes(b"t", bytes);
        }
        w.mission_index = m;
        w.checkpoint();
        assert!(w.fatal.is_none(), "{:?}", w.fatal);
    }
    let whole = std::fs::read(&log).unwrap();
    let first = whole.len();
    // a third checkpoint's bytes, of a run that then crashed and restarts from mission 200
    w.digest.absorb_bytes(b"t", b"third");
    w.mission_index = 300;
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
