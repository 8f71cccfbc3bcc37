//! A run over hosts (issue 15): its processes in two iceoryx2 domains of their own on this
//! machine (their own prefix and root path: no shared memory crosses), joined only by zenoh
//! over TCP on 127.0.0.1 through one bridge per domain. Every verdict is a digest against the
//! run in one process, or what is left after a kill; waits only bound how long a failure takes
//! to show.

use std::path::{Path, PathBuf};

use memas_tests::hosts::*;
use memas_tests::{
    memas, memas_ok, memas_spawn, run_summary, scratch, small_predator_set, spawn_job, summary,
    wait_exit, wait_for_file, wait_for_mission,
};

#[test]
fn a_run_over_two_domains_gives_the_digest_of_the_run_in_one_process() {
    let (h, r, _) = over_hosts_and_in_one(
        "two-local",
        &two_local(),
        &[
            "--missions",
            "400",
            "--seed",
            "7",
            "--set",
            "runtime.measure_steps=true",
        ],
        &[],
    );
    let steps = h["steps"].as_u64().unwrap();
    assert!(steps >= 2000, "compared only {steps} steps");
    // no process waits out its 50 ms tick for a frame that has come (a bridge that took a
    // doorbell no one rings did, every step)
    let p50 = h["step_us"]["p50"].as_f64().unwrap();
    assert!(p50 < 20_000.0, "median world step {p50} µs");
    assert_eq!(h["steps"], r["steps"]);
    assert_eq!(h["digest"], r["digest"]);
    assert_eq!(h["success_rate_by_block"], r["success_rate_by_block"]);
    assert_eq!(h["rejected_frames_total"], 0);
}

#[test]
fn demonstrations_and_predictions_across_hosts_give_the_digest_of_the_run_in_one_process() {
    // Fig. 5's BD: navigators that predict with the predators' own networks and learn from
    // each other's demonstrations, a navigator and a predator in each domain, so that requests,
    // demonstrations, reports and every phase cross zenoh
    let p = scratch("hosts-bd-predators").join("predators");
    let ps = p.to_str().unwrap();
    memas_ok(&small_predator_set(&p));
    let hosts = scratch("hosts-bd-file").join("split.toml");
    let zenoh = Path::new(env!("CARGO_MANIFEST_DIR")).join("../broker-config/zenoh.json5");
    std::fs::write(
        &hosts,
        format!(
            "[zenoh]\nconfig = {:?}\n\n[[host]]\nname = \"a\"\nruns = [\"world\", \"navigator-0\", \
             \"predator-0\"]\nlisten = [\"tcp/127.0.0.1:0\"]\n\n[[host]]\nname = \"b\"\nruns = \
             [\"navigator-1\", \"navigator-2\", \"predator-1\", \"predator-2\"]\nconnect = [\"a\"]\n",
            zenoh.display()
        ),
    )
    .unwrap();
    let ckpt = format!("predator.checkpoints={ps}");
    let data = format!("navigator.prediction.data={ps}/opponent-data.bin");
    let (h, r, _) = over_hosts_and_in_one(
        "hosts-bd",
        &hosts,
        &[
            "--missions",
            "150",
            "--seed",
            "5",
            "--set",
            "predator.policy=frozen",
            "--set",
            &ckpt,
            "--set",
            &data,
            "--set",
            "navigator.social=memas",
            "--set",
            "navigator.prediction.enabled=true",
            "--set",
            r#"navigator.prediction.models=[["actual"]]"#,
        ],
        &[],
    );
    let steps = h["steps"].as_u64().unwrap();
    assert!(steps >= 1000, "compared only {steps} steps");
    assert_eq!(h["digest"], r["digest"]);
    let served: u64 = h["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["demos_served"].as_u64().unwrap_or(0))
        .sum();
    assert!(served > 0, "no demonstration crossed");
}

/// A zenoh router (`memas router`) on a free port of 127.0.0.1, as a Job, and its endpoint,
/// once it says it listens.
fn router() -> (memas_tests::Job, String) {
    use std::io::BufRead;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let zenoh = zenoh_json5();
    let mut job = spawn_job(&[
        "router",
        "--listen",
        &ep,
        "--zenoh-config",
        zenoh.to_str().unwrap(),
    ]);
    let out = job.child.stdout.take().unwrap();
    let first = std::io::BufReader::new(out).lines().next();
    let first = first.and_then(Result::ok).unwrap_or_default();
    assert!(first.contains("listening on"), "the router said {first:?}");
    (job, ep)
}

/// A hosts file of the default split whose bridges meet through the router at `ep`.
fn router_hosts_file(name: &str, ep: &str) -> PathBuf {
    let hosts = scratch(name).join("router.toml");
    std::fs::write(
        &hosts,
        format!(
            "[zenoh]\nconfig = {:?}\nrouter = [{ep:?}]\n\n[[host]]\nname = \"a\"\nruns = \
             [\"world\", \"navigators\"]\n\n[[host]]\nname = \"b\"\nruns = [\"predators\"]\n",
            zenoh_json5().display()
        ),
    )
    .unwrap();
    hosts
}

/// The count that follows `after` in the stop line of each bridge of the launch in `d`
/// ("… 12 in, 3 refused, 0 dropped …"), added up.
fn from_bridges(d: &Path, after: &str) -> u64 {
    std::fs::read_dir(d.join("logs"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("bridge-"))
        .filter_map(|e| {
            let log = std::fs::read_to_string(e.path()).unwrap_or_default();
            let line = log.lines().find(|l| l.contains("stopped:"))?.to_string();
            line.split(after)
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse::<u64>()
                .ok()
        })
        .sum()
}

/// What the bridges of the launch in `d` refused, in all (from their logs' last words).
fn refused_by_bridges(d: &Path) -> u64 {
    from_bridges(d, " in, ")
}

#[test]
fn a_stranger_on_the_runs_zenoh_network_is_refused_and_replays_change_nothing() {
    // the run's router, its namespace (the run id is on the command line: no secret), and
    // every service the stranger hears: random bytes, genuine frames with a bit flipped or
    // re-tagged with another key, and genuine frames replayed as they came
    let (mut router, ep) = router();
    let hosts = router_hosts_file("hosts-stranger-file", &ep);
    let d = scratch("hosts-stranger");
    let mut job = launch_over(&hosts, "300", &d, &["--seed", "8"]);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    wait_for_mission(&d, 2);
    let run_id = processes(&d)["run_id"].as_str().unwrap().to_string();
    let spray = std::process::Command::new(memas_tests::bin("memas-zenoh-spray"))
        .args(["--router", &ep, "--run-id", &run_id, "--frames", "2000"])
        .arg("--zenoh-config")
        .arg(zenoh_json5())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&spray.stderr);
    assert!(spray.status.success(), "{err}");
    let put: u64 = String::from_utf8_lossy(&spray.stdout)
        .trim()
        .parse()
        .unwrap();
    assert_eq!(put, 2000, "{err}");
    let (status, err) = wait_exit(&mut job.child, 120);
    assert!(status.success(), "{err}");
    let r = run_summary("hosts-stranger-run", &["--missions", "300", "--seed", "8"]);
    assert_eq!(summary(&d)["digest"], r["digest"]);
    // the three forged kinds were refused at the border (some may have come after the run's
    // last frames, so not all of them were heard)
    let refused = refused_by_bridges(&d);
    assert!(refused > 0, "the bridges refused nothing of {put} frames");
    eprintln!("{put} frames put by a stranger; the bridges refused {refused}");
    router.signal("-INT");
    let _ = wait_exit(&mut router.child, 30);
}

/// What the bridges of the launch in `d` dropped from zenoh before any check, in all.
fn dropped_by_bridges(d: &Path) -> u64 {
    from_bridges(d, " refused, ")
}

#[test]
fn a_flood_of_long_frames_on_zenoh_is_dropped_before_it_is_read_and_bounded_in_memory() {
    // a stranger on the run's router puts 256 KiB frames, as fast as it can, on the services
    // it hears: a fixed-size service's are dropped by the bridge before they are copied, the
    // rest wait in a queue bounded in bytes (memas_bridge::IN_BYTES); the bridges' memory stays
    // bounded and their logs say how many were dropped (issue 29: an unbounded channel took
    // every arrival before any check)
    let (mut router, ep) = router();
    let hosts = router_hosts_file("hosts-flood-file", &ep);
    let d = scratch("hosts-flood");
    let mut job = launch_over(&hosts, "1500", &d, &[]);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    wait_for_mission(&d, 2);
    let p = processes(&d);
    let run_id = p["run_id"].as_str().unwrap().to_string();
    let bridges: Vec<u64> = p["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["name"].as_str().is_some_and(|n| n.starts_with("bridge")))
        .filter_map(|x| x["pid"].as_u64())
        .collect();
    assert!(!bridges.is_empty(), "{p}");
    let before: Vec<u64> = bridges.iter().filter_map(|&b| rss_kib(b)).collect();
    let mut spray = std::process::Command::new(memas_tests::bin("memas-zenoh-spray"))
        .args(["--router", &ep, "--run-id", &run_id, "--frames", "1000"])
        .args(["--long", "262144", "--pace-us", "0"])
        .arg("--zenoh-config")
        .arg(zenoh_json5())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut peak = before.clone();
    while spray.try_wait().unwrap().is_none() {
        for (k, &b) in bridges.iter().enumerate() {
            if let (Some(r), Some(m)) = (rss_kib(b), peak.get_mut(k)) {
                *m = (*m).max(r);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = spray.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // the run ends, by itself: at its last mission, or at a deadline if the flood crowded
    // a frame of its own out of the bounded queue (a flood may cost frames, never memory)
    let (status, err) = wait_exit(&mut job.child, 180);
    let dropped = dropped_by_bridges(&d);
    eprintln!(
        "bridges' RSS (KiB): before {before:?}, peak {peak:?}; {dropped} frames dropped; the \
         run: {status} {}",
        err.lines().last().unwrap_or("")
    );
    assert!(dropped > 0, "the bridges dropped nothing: {err}");
    for (a, b) in before.iter().zip(&peak) {
        assert!(
            *b < a + 64 * 1024,
            "a bridge's RSS {a} → {b} KiB under the flood"
        );
    }
    router.signal("-INT");
    let _ = wait_exit(&mut router.child, 30);
}

#[test]
fn two_runs_over_the_same_zenoh_router_keep_to_themselves() {
    // the same hosts file, so the same zenoh endpoint, for both: each run's bridges meet
    // through one router, and only each run's own namespace (memas/<run id>) keeps them apart
    // — a frame of the other run reaching a bridge would be refused (another run key), and
    // counted
    let (mut router, ep) = router();
    let hosts = router_hosts_file("hosts-twin-file", &ep);
    let dirs = [scratch("hosts-twin-a"), scratch("hosts-twin-b")];
    let children: Vec<_> = dirs
        .iter()
        .zip(["3", "4"])
        .map(|(d, seed)| {
            memas_spawn(&[
                "launch",
                "--hosts",
                hosts.to_str().unwrap(),
                "--missions",
                "150",
                "--seed",
                seed,
                "--out",
                d.to_str().unwrap(),
            ])
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for (d, seed) in dirs.iter().zip(["3", "4"]) {
        let r = run_summary(
            &format!("hosts-twin-run-{seed}"),
            &["--missions", "150", "--seed", seed],
        );
        assert_eq!(summary(d)["digest"], r["digest"], "seed {seed}");
        assert_eq!(summary(d)["rejected_frames_total"], 0, "seed {seed}");
        bridges_relayed_and_refused_none(d, &[]);
    }
    assert_ne!(summary(&dirs[0])["digest"], summary(&dirs[1])["digest"]);
    // the router outlives the runs, and stops on Ctrl-C
    router.signal("-INT");
    let (status, err) = wait_exit(&mut router.child, 30);
    assert!(status.success(), "{err}");
}

#[test]
fn a_predator_killed_on_the_second_host_stops_the_run_naming_it_and_leaves_nothing() {
    let d = scratch("hosts-kill");
    let hosts = two_local();
    let (mut job, procs) = endless_over(&two_local(), &d, &[]);
    let list = procs["processes"].as_array().unwrap().clone();
    assert_eq!(list.len(), 9, "the world, six agents, two bridges: {procs}");
    let victim = list.iter().find(|p| p["name"] == "predator-1").unwrap();
    assert_eq!(victim["host"], "b");
    let pid = victim["pid"].as_u64().unwrap();
    // under way across the hosts: `memas ps` shows every host's processes, each with its host,
    // and the predators' status comes over from host b
    wait_for_mission(&d, 3);
    let ps = memas_ok(&["ps", d.to_str().unwrap(), "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&ps.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 9);
    assert!(rows.iter().all(|r| r["state"] == "running"), "{rows:?}");
    let pred = rows.iter().find(|r| r["name"] == "predator-2").unwrap();
    assert_eq!(pred["host"], "b");
    assert!(pred["mission"].is_u64(), "no status from host b: {pred}");
    let table = String::from_utf8_lossy(&memas_ok(&["ps", d.to_str().unwrap()]).stdout).to_string();
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("NAME") && l.contains(" HOST ")),
        "{table}"
    );
    // the graph over hosts: each host's services, the bridges relaying between them
    let g = memas_ok(&["graph", d.to_str().unwrap(), "--seconds", "0.5"]);
    let g = String::from_utf8_lossy(&g.stdout).to_string();
    let line = |s: &str| {
        g.lines()
            .find(|l| l.starts_with(s))
            .unwrap_or("")
            .to_string()
    };
    assert!(
        line("sim/agent/3/obs@b ").ends_with(" -> predator-0"),
        "{g}"
    );
    assert!(line("sim/agent/3/obs@b ").contains("bridge-"), "{g}");
    assert!(
        line("sim/agent/3/obs@a ").contains("world -> bridge-"),
        "{g}"
    );
    assert!(
        line("sim/agent/0/obs@a ").ends_with("world -> navigator-0"),
        "{g}"
    );
    assert!(g.contains("predator-1@b"), "{g}");
    kill_and_see_the_run_stop(&mut job, &procs, pid);
    // and `--hosts` is a launch's: a run in one process says so
    let e = memas(&["run", "--hosts", hosts.to_str().unwrap(), "--missions", "1"]);
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("--hosts"));
}

#[test]
fn a_lost_link_between_hosts_stops_the_run_naming_the_host_and_never_hangs() {
    // the bridge of host b frozen (SIGSTOP): its link stays open and carries nothing, as a
    // network that silently drops everything would; the world's deadline names what it waited
    // for, with its host
    let d = scratch("hosts-lost-link");
    let (mut job, procs) = endless_over(&two_local(), &d, &["--set", "runtime.deadline_s=5"]);
    let list = procs["processes"].as_array().unwrap().clone();
    let bridge = list.iter().find(|p| p["name"] == "bridge-b").unwrap();
    wait_for_mission(&d, 3);
    memas_tests::signal(&bridge["pid"].as_u64().unwrap().to_string(), "-STOP");
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_ne!(status.code(), Some(0), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("deadline") && last.contains(", host b)"),
        "{err}"
    );
    nothing_left(&procs);
}

#[test]
fn a_strangers_tokens_and_replayed_heartbeats_hide_no_lost_host() {
    // a stranger on the run's router holds a liveliness token for every domain (the keys the
    // bridges once used) and replays every heartbeat it hears at full speed; host b's bridge
    // is then frozen, its link open. The world's deadline is far beyond the test's wait: only
    // the bridges' heartbeats can stop the run (issue 29: a stranger's token hid the loss and
    // the run waited for ever)
    let (mut router, ep) = router();
    let hosts = router_hosts_file("hosts-hide-file", &ep);
    let d = scratch("hosts-hide");
    let (mut job, procs) = endless_over(&hosts, &d, &["--set", "runtime.deadline_s=600"]);
    wait_for_mission(&d, 2);
    let run_id = procs["run_id"].as_str().unwrap().to_string();
    let mut spray = std::process::Command::new(memas_tests::bin("memas-zenoh-spray"))
        .args(["--router", &ep, "--run-id", &run_id, "--hide", "60"])
        .arg("--zenoh-config")
        .arg(zenoh_json5())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // the stranger has heard (and replays) the bridges' beats before the freeze
    std::thread::sleep(std::time::Duration::from_secs(3));
    let list = procs["processes"].as_array().unwrap();
    let bridge = list.iter().find(|p| p["name"] == "bridge-b").unwrap();
    memas_tests::signal(&bridge["pid"].as_u64().unwrap().to_string(), "-STOP");
    let t0 = std::time::Instant::now();
    let (status, err) = wait_exit(&mut job.child, 50);
    let took = t0.elapsed();
    let _ = spray.kill();
    let out = spray.wait_with_output().unwrap();
    let replayed: u64 = String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()
        .and_then(|l| l.trim().parse().ok())
        .unwrap_or(0);
    eprintln!(
        "stopped {:.1} s after the freeze; the stranger replayed {replayed} heartbeats",
        took.as_secs_f64(),
    );
    assert!(replayed > 0, "the stranger heard no heartbeat to replay");
    assert_eq!(status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("lost a link between hosts") && last.contains("no heartbeat"),
        "{err}"
    );
    nothing_left(&procs);
    router.signal("-INT");
    let _ = wait_exit(&mut router.child, 30);
}

/// Over zenoh's QUIC transport, TLS 1.3 with certificates (the opt-in feature `memas-bridge/tls`:
/// `cargo test -p memas-tests --features tls --test it multihost::tls`, run by `.ci/run`).
#[cfg(feature = "tls")]
mod tls;

#[test]
fn a_refused_hosts_file_names_the_host_and_key_and_leaves_no_folder() {
    // a bad port, and a copied file whose zenoh file is not where its relative path says:
    // refused before anything starts (they failed once the run had started, with zenoh's
    // "invalid port value at …lib.rs:62"), and --out is not made (it held a lone memas.lock)
    let two = std::fs::read_to_string(two_local()).unwrap();
    let dir = scratch("hosts-refused");
    for (name, text, said) in [
        (
            "port.toml",
            two.replace("tcp/127.0.0.1:0", "tcp/127.0.0.1:99999"),
            "host \"a\": listen: tcp/127.0.0.1:99999: port \"99999\" is no port",
        ),
        (
            "copied.toml",
            two.replace(
                "[zenoh]\n",
                "[zenoh]\nconfig = \"../../broker-config/zenoh.json5\"\n",
            ),
            "[zenoh] config = \"../../broker-config/zenoh.json5\"",
        ),
    ] {
        let hosts = dir.join(name);
        std::fs::write(&hosts, text).unwrap();
        let out = dir.join(format!("{name}-out"));
        let e = memas(&[
            "launch",
            "--hosts",
            hosts.to_str().unwrap(),
            "--missions",
            "5",
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&e.stderr);
        assert_eq!(e.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(said) && !err.contains(".rs:"), "{name}: {err}");
        assert!(!out.exists(), "{name}: --out was made");
    }
}
