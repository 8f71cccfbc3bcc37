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
        &["--missions", "400", "--seed", "7"],
        &[],
    );
    let steps = h["steps"].as_u64().unwrap();
    assert!(steps >= 2000, "compared only {steps} steps");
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

/// What the bridges of the launch in `d` refused, in all (from their logs' last words).
fn refused_by_bridges(d: &Path) -> u64 {
    std::fs::read_dir(d.join("logs"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("bridge-"))
        .map(|e| {
            let log = std::fs::read_to_string(e.path()).unwrap_or_default();
            log.lines()
                .find(|l| l.contains("stopped:"))
                .and_then(|l| l.rsplit(" in, ").next())
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.parse::<u64>().ok())
                .unwrap_or(0)
        })
        .sum()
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
        last.contains("deadline") && last.contains("(host b)"),
        "{err}"
    );
    nothing_left(&procs);
}
