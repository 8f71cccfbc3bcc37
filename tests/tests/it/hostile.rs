//! Hostile processes on a live run (issue 7): a stranger spraying malformed frames on every
//! service, and a process of another run trying to open the run's services. The spray's count
//! is exact however busy the cores are, because the spray waits, every few rounds, until the
//! run has counted what it delivered (see docs/reliability.md); the tests of this module take
//! turns, so that two sprayed runs never compete; the two long ones are ignored, and `.ci/run`
//! runs them alone on the machine (`--release … --test it -- --ignored hostile::`).

use std::process::Command;
use std::sync::Mutex;

use memas_tests::{
    bin, launch_in_background, memas_ok, pid_of, scratch, summary, wait_for_mission,
};

/// Held by each test for its whole length: one live run at a time on the machine's cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// `memas-spray` on every service of the 6-agent launch in `d` (its `processes.json` is `procs`).
fn sprayer(d: &std::path::Path, procs: &serde_json::Value) -> Command {
    let mut c = Command::new(bin("memas-spray"));
    c.arg("--iox-config")
        .arg(d.join("config/iceoryx2.toml"))
        .args(["--run-id", procs["run_id"].as_str().unwrap()])
        .args(["--agents", "6", "--all"]);
    c
}

/// Spray `frames` malformed frames on every service of a live 3-navigator, 3-predator run of
/// `missions` missions, `pace_us` between rounds, waiting for the run to count them every
/// `confirm_every` rounds (statuses every 20 ms: [`launch_in_background`]); every delivery is counted as a rejection by
/// the process it reached, under its service, and the digest is that of the undisturbed run.
fn spray_every_service(
    name: &str,
    missions: &str,
    frames: usize,
    pace_us: u64,
    confirm_every: u32,
    forged: bool,
) {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch(name);
    let (child, procs) = launch_in_background(&[
        "--missions",
        missions,
        "--seed",
        "5",
        "--out",
        d.to_str().unwrap(),
    ]);
    // spray once the world is running missions (its status says so), long before the end
    wait_for_mission(&d, 1);
    let t0 = std::time::Instant::now();
    let spray = sprayer(&d, &procs)
        .args(["--frames", &frames.to_string()])
        .args(["--pace-us", &pace_us.to_string()])
        // at most `confirm_every` of its frames unread on a connection (the smallest queue: 8)
        .args(["--confirm-every", &confirm_every.to_string()])
        .args(forged.then_some("--forged"))
        .output()
        .unwrap();
    assert!(
        spray.status.success(),
        "{}",
        String::from_utf8_lossy(&spray.stderr)
    );
    let delivered: u64 = String::from_utf8_lossy(&spray.stdout)
        .trim()
        .parse()
        .unwrap();
    eprintln!(
        "{frames} frames sprayed on every service in {:.1} s: {delivered} deliveries",
        t0.elapsed().as_secs_f64()
    );
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&d);
    eprintln!("the sprayed run took {} s", s["wall_s"]);
    assert!(
        delivered > frames as u64 / 2,
        "only {delivered} deliveries of {frames} frames"
    );
    assert_eq!(
        s["rejected_frames_total"].as_u64().unwrap(),
        delivered,
        "world {} agents {:?}",
        s["rejected_frames"],
        s["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| &a["rejected_by"])
            .collect::<Vec<_>>()
    );
    // counted where they arrived: the world's action services, the agents' own services;
    // and every one for its tag, before anything read it (the spray holds no run key)
    let mut services: Vec<String> = s["rejected_frames"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    for a in s["agents"].as_array().unwrap() {
        services.extend(a["rejected_by"].as_object().unwrap().keys().cloned());
    }
    // replayed genuine frames pass their tag and are dropped by the protocol's own checks
    let replayed = [": stale", ": duplicate", ": unexpected"];
    assert!(
        services
            .iter()
            .all(|k| k.ends_with(": auth") || forged && replayed.iter().any(|r| k.ends_with(r))),
        "rejected for another reason than the tag: {services:?}"
    );
    assert_eq!(
        forged,
        services
            .iter()
            .any(|k| replayed.iter().any(|r| k.ends_with(r))),
        "{services:?}"
    );
    for want in [
        "sim/agent/0/act",
        "sim/agent/5/obs",
        "sim/agent/1/demo_req",
        "sim/agent/2/demo",
        "sim/reports",
        "sim/control",
    ] {
        assert!(
            services.iter().any(|k| k.starts_with(want)),
            "nothing counted on {want}: {services:?}"
        );
    }
    let r = scratch(&format!("{name}-run"));
    memas_ok(&[
        "run",
        "--missions",
        missions,
        "--seed",
        "5",
        "--out",
        r.to_str().unwrap(),
    ]);
    assert_eq!(s["digest"], summary(&r)["digest"]);
}

#[test]
fn a_foreign_publisher_on_every_service_is_counted_and_dropped_and_changes_nothing() {
    spray_every_service("spray", "3000", 1_700, 10_000, 4, false);
}

/// Frames made from the run's own (issue 16): valid headers of the run with random bodies,
/// genuine frames with one bit flipped, and genuine frames replayed as they were. The first
/// two fail their tag; the replays pass it and are dropped as stale or duplicates.
#[test]
fn forged_and_replayed_frames_of_the_run_are_counted_and_change_nothing() {
    spray_every_service("spray-forged", "3000", 1_750, 10_000, 4, true);
}

/// The figure: 100 000 frames (≈ 20 s of spraying at 5 ms a round, 25–60 s with the
/// confirmations). The run must outlast the spray: 25 000 missions once took 29 s with
/// doorbells, and the spray's last frames then went to processes that had ended (the spray
/// now says so when a process reports itself done). `cargo test --release -p memas-tests
/// --test it -- --ignored hostile::`.
#[test]
#[ignore = "a stress run of ≈ 2 min; run with --ignored"]
fn a_hundred_thousand_foreign_frames_change_nothing() {
    spray_every_service("spray-100k", "60000", 100_000, 5_000, 6, true);
}

#[test]
fn a_process_of_another_run_cannot_open_its_services() {
    // it has the run's config (and so its prefix) but another run id: the services' attributes
    // (run id, protocol version) refuse it
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("other-run");
    let (child, procs) =
        launch_in_background(&["--missions", "3000", "--out", d.to_str().unwrap()]);
    wait_for_mission(&d, 1);
    let spray = sprayer(&d, &procs)
        .args(["--as-run", "deadbeef", "--frames", "68", "--pace-us", "0"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&spray.stderr);
    assert_eq!(String::from_utf8_lossy(&spray.stdout).trim(), "0", "{err}");
    assert!(
        err.contains("68 sends refused") && err.contains("ncompatible"),
        "{err}"
    );
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary(&d)["rejected_frames_total"], 0);
}

/// `kill -SIG pid`.
fn signal(sig: &str, pid: u64) -> std::process::ExitStatus {
    Command::new("kill")
        .args([sig, &pid.to_string()])
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap()
}

/// A launch into `d` far longer than any test, whose deadline is 2 s.
fn long_launch_with_a_2s_deadline(d: &std::path::Path) -> (std::process::Child, serde_json::Value) {
    launch_in_background(&[
        "--missions",
        "100000",
        "--set",
        "runtime.deadline_s=2",
        "--out",
        d.to_str().unwrap(),
    ])
}

/// An agent frozen (SIGSTOP) while a flood of frames — forged, and replays of genuine ones that
/// pass their tag — reaches the world: the world's deadline still fires, because dropped
/// frames never reset it, and it names the frozen process, not the ones blocked behind it.
#[test]
fn a_frozen_agent_is_named_by_the_deadline_though_a_flood_goes_on() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("frozen");
    let (child, procs) = long_launch_with_a_2s_deadline(&d);
    wait_for_mission(&d, 1);
    let pid = |name: &str| pid_of(&procs, name);
    let frozen = pid("predator-1");
    let mut spray = sprayer(&d, &procs)
        .args(["--forged", "--frames", "400000", "--pace-us", "1000"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // let the spray read its genuine frames first (it waits for them up to 3 s)
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(signal("-STOP", frozen).success());
    let out = child.wait_with_output().unwrap();
    // the run stopped while the flood went on (it lasts ≈ 12 s; before, each replay that
    // passed its tag reset the world's deadline, and it fired only once the flood ended)
    let flooding = spray.try_wait().unwrap().is_none();
    let _ = signal("-CONT", frozen);
    let _ = spray.kill();
    let _ = spray.wait();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("deadline of 2 s missed") && err.contains("waiting for predator-1"),
        "{err}"
    );
    // with its pid, from the launcher (issue 29), and no one else
    let frozen_named = format!("waiting for predator-1 (pid {frozen})");
    assert!(err.contains(&frozen_named), "{err}");
    assert!(
        !err.contains(&format!("{frozen_named}, ")) && !err.contains(", predator-1"),
        "only the frozen one is named: {err}"
    );
    assert!(flooding, "the deadline fired only after the flood: {err}");
}

/// A navigator frozen while a stranger floods the world's `sim/agent/0/act` as fast as it
/// can with 256 KiB frames: the world's deadline still fires within the deadline + 5 s and
/// names the frozen navigator (issue 29: before, the world stayed inside its drain, taking
/// frames as fast as they came and computing each one's tag, and no deadline was checked —
/// no error 40 s later). Alone on the machine, as `.ci/run` runs the ignored tests.
#[test]
#[ignore = "a full-speed flood: run alone with --ignored (.ci/run does)"]
fn a_full_speed_flood_of_long_frames_does_not_hold_off_the_deadline() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("flood-long");
    let (mut child, procs) = long_launch_with_a_2s_deadline(&d);
    wait_for_mission(&d, 1);
    let pid = |name: &str| pid_of(&procs, name);
    let (frozen, world) = (pid("navigator-0"), pid("world"));
    let mut spray = Command::new(bin("memas-spray"))
        .arg("--iox-config")
        .arg(d.join("config/iceoryx2.toml"))
        .args(["--run-id", procs["run_id"].as_str().unwrap()])
        .args(["--agents", "6", "--agent", "0", "--long", "262144"])
        .args(["--pace-us", "0", "--frames", "1000000000"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // the flood under way: the world has refused long frames (its status counts them)
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let rss = |pid: u64| -> Option<u64> {
        let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        let l = s.lines().find(|l| l.starts_with("VmRSS:"))?;
        l.split_whitespace().nth(1)?.parse().ok()
    };
    let rss_before = rss(world);
    assert!(signal("-STOP", frozen).success());
    let t0 = std::time::Instant::now();
    let mut rss_last = rss_before;
    let ended = loop {
        if child.try_wait().unwrap().is_some() {
            break true;
        }
        if t0.elapsed() > std::time::Duration::from_secs(60) {
            break false;
        }
        rss_last = rss(world).or(rss_last);
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let took = t0.elapsed();
    let flooding = spray.try_wait().unwrap().is_none();
    let _ = signal("-CONT", frozen);
    let _ = spray.kill();
    let spray_err = spray.wait_with_output().unwrap().stderr;
    if !ended {
        let _ = child.kill();
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(ended, "no end 60 s after the freeze: {err}");
    assert!(
        flooding,
        "the flood stopped first: {}",
        String::from_utf8_lossy(&spray_err)
    );
    assert!(
        err.contains("deadline of 2 s missed") && err.contains("waiting for navigator-0"),
        "{err}"
    );
    assert!(
        took < std::time::Duration::from_secs(7),
        "the deadline fired {:.1} s after the freeze (deadline 2 s)",
        took.as_secs_f64()
    );
    let world_log = std::fs::metadata(d.join("logs/world.log")).map_or(0, |m| m.len());
    eprintln!(
        "deadline fired {:.2} s after the freeze; the world's RSS {rss_before:?} → {rss_last:?} \
         KiB; its log {world_log} bytes",
        took.as_secs_f64()
    );
    assert!(world_log < 64 * 1024, "the world's log: {world_log} bytes");
    if let (Some(a), Some(b)) = (rss_before, rss_last) {
        assert!(b < a + 16 * 1024, "the world's RSS {a} → {b} KiB");
    }
}

/// A navigator frozen mid-run: whoever waits for it — a student for its demonstration, or the
/// world for its action — fails naming it, and the launcher's message carries that, not just
/// "navigator k died".
#[test]
fn a_frozen_navigator_is_named_by_whoever_waits_for_it() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let d = scratch("frozen-teacher");
    let (child, procs) = long_launch_with_a_2s_deadline(&d);
    wait_for_mission(&d, 50);
    let frozen = pid_of(&procs, "navigator-0").to_string();
    assert!(Command::new("kill")
        .args(["-STOP", &frozen])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    let _ = Command::new("kill")
        .args(["-CONT", &frozen])
        .stderr(std::process::Stdio::null())
        .status();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("waiting for navigator-0"), "{err}");
}
