//! The live system over real processes (issue 3): determinism against the in-process run,
//! a killed agent, two runs side by side, a foreign publisher, teacher exchanges. No test
//! depends on timing for its verdict; waits only bound how long a failure takes to show.

use std::process::Command;
use std::time::Duration;

use memas_tests::{
    alive, launch_in_background, memas, memas_ok, memas_spawn, run_summary, scratch, shm_entries,
    summary, wait_exit, wait_for_mission,
};

fn run_pair(name: &str, extra: &[&str]) -> (serde_json::Value, serde_json::Value) {
    let a = scratch(&format!("{name}-launch"));
    let b = scratch(&format!("{name}-run"));
    let mut la = vec!["launch", "--out", a.to_str().unwrap()];
    la.extend(extra);
    let out = memas(&la);
    assert!(
        out.status.success(),
        "launch: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut lb = vec!["run", "--out", b.to_str().unwrap()];
    lb.extend(extra);
    let out = memas(&lb);
    assert!(
        out.status.success(),
        "run: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let procs: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("processes.json")).unwrap()).unwrap();
    for p in procs["processes"].as_array().unwrap() {
        assert_eq!(p["exit"], "exit code 0", "{p}");
    }
    (summary(&a), summary(&b))
}

#[test]
fn launch_and_run_give_the_same_digest_over_2000_steps() {
    let (l, r) = run_pair("digest", &["--missions", "400", "--seed", "7"]);
    let steps = l["steps"].as_u64().unwrap();
    assert!(steps >= 2000, "compared only {steps} steps");
    assert_eq!(l["steps"], r["steps"]);
    assert_eq!(l["digest"], r["digest"]);
    assert_eq!(l["success_rate_by_block"], r["success_rate_by_block"]);
    assert_eq!(l["f2_nodes"], r["f2_nodes"]);
    assert_eq!(l["rejected_frames_total"], 0);
    // teacher exchanges happened over IPC, every request answered
    let agents = l["agents"].as_array().unwrap();
    let sum = |k: &str| {
        agents
            .iter()
            .map(|a| a[k].as_u64().unwrap_or(0))
            .sum::<u64>()
    };
    // (the counters are each agent's last mission report: a teacher whose mission ended early
    // reports before it serves the rest of that mission's requests, so served ≤ requested)
    assert!(sum("demos_served") > 0);
    assert!(sum("demos_served") <= sum("demos_requested"));
    assert_eq!(sum("demos_received"), sum("demos_requested"));
    assert_eq!(l["demos_served"], r["demos_served"]);
}

#[test]
fn a_launch_that_spins_before_blocking_gives_the_same_digest() {
    // every process spins 200 µs watching its services before it blocks (runtime.spin_us)
    let (l, r) = run_pair(
        "spin",
        &[
            "--missions",
            "60",
            "--seed",
            "3",
            "--set",
            "runtime.spin_us=200",
        ],
    );
    assert!(l["steps"].as_u64().unwrap() > 200);
    assert_eq!(l["digest"], r["digest"]);
    let bad = memas(&["run", "--missions", "1", "--set", "runtime.spin_us=20000"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("runtime.spin_us"));
}

#[test]
fn a_launch_whose_processes_wait_on_doorbells_gives_the_same_digest_without_waiting_for_ticks() {
    // every process blocks on a futex word of its own that its publishers ring
    // (runtime.doorbell, the default), with demonstrations, reports and control all ringing: a ring
    // lost would leave its step to the loop's 50 ms tick, so the median step tells
    let (l, r) = run_pair(
        "doorbell",
        &[
            "--missions",
            "60",
            "--seed",
            "3",
            "--set",
            "runtime.measure_steps=true",
        ],
    );
    assert!(l["steps"].as_u64().unwrap() > 200);
    assert_eq!(l["digest"], r["digest"]);
    let p50 = l["step_us"]["p50"].as_f64().unwrap();
    assert!(p50 < 20_000.0, "median world step {p50} µs: rings lost");
}

#[test]
fn two_launches_at_once_keep_to_themselves() {
    let a = scratch("twin-a");
    let b = scratch("twin-b");
    let pa = memas_spawn(&[
        "launch",
        "--missions",
        "150",
        "--seed",
        "3",
        "--out",
        a.to_str().unwrap(),
    ]);
    let pb = memas_spawn(&[
        "launch",
        "--missions",
        "150",
        "--seed",
        "4",
        "--out",
        b.to_str().unwrap(),
    ]);
    let (oa, ob) = (
        pa.wait_with_output().unwrap(),
        pb.wait_with_output().unwrap(),
    );
    assert!(
        oa.status.success(),
        "{}",
        String::from_utf8_lossy(&oa.stderr)
    );
    assert!(
        ob.status.success(),
        "{}",
        String::from_utf8_lossy(&ob.stderr)
    );
    for (d, seed) in [(&a, "3"), (&b, "4")] {
        let r = run_summary(
            &format!("twin-run-{seed}"),
            &["--missions", "150", "--seed", seed],
        );
        assert_eq!(summary(d)["digest"], r["digest"], "seed {seed}");
    }
    assert_ne!(summary(&a)["digest"], summary(&b)["digest"]);
}

#[test]
fn killing_a_navigator_stops_the_run_with_exit_3_and_leaves_nothing() {
    let d = scratch("kill");
    let (mut child, procs) = launch_in_background(&[
        "--missions",
        "1000000",
        "--record",
        "--out",
        d.to_str().unwrap(),
    ]);
    let prefix = procs["prefix"].as_str().unwrap().to_string();
    let list = procs["processes"].as_array().unwrap().clone();
    assert_eq!(list.len(), 7);
    let victim = list.iter().find(|p| p["name"] == "navigator-1").unwrap();
    let pid = victim["pid"].as_u64().unwrap();
    // let it run a little; `memas ps` sees all seven processes alive
    std::thread::sleep(Duration::from_millis(500));
    let ps = memas_ok(&["ps", d.to_str().unwrap(), "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&ps.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 7);
    assert!(rows.iter().all(|r| r["state"] == "running"), "{rows:?}");
    assert!(
        rows.iter()
            .all(|r| r["rss_kib"].as_u64().is_some_and(|k| k > 0)),
        "{rows:?}"
    );
    // `memas top`: two refreshes, the second with every process's CPU share
    let top = memas_ok(&[
        "top",
        d.to_str().unwrap(),
        "--every",
        "0.3",
        "--frames",
        "2",
    ]);
    let screen = String::from_utf8_lossy(&top.stdout);
    let second = screen.rsplit("memas top").next().unwrap();
    let lines: Vec<&str> = second.lines().filter(|l| l.contains(" running ")).collect();
    assert_eq!(lines.len(), 7, "{screen}");
    for l in &lines {
        let cpu = l.split_whitespace().nth(3).unwrap();
        assert!(cpu.parse::<f64>().is_ok(), "no CPU % in {l:?}");
    }
    assert!(Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap()
        .success());
    let (status, err) = wait_exit(&mut child, 60);
    assert_eq!(status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: ")
            && last.contains("navigator 1")
            && last.contains(&pid.to_string()),
        "{err}"
    );
    for p in &list {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(shm_entries(&prefix), Vec::<String>::new());
    // `memas ps` names the killed process, how it died, and what stopped the run
    let ps = memas_ok(&["ps", d.to_str().unwrap()]);
    let table = String::from_utf8_lossy(&ps.stdout);
    let victim_row = table
        .lines()
        .find(|l| l.starts_with("navigator-1 "))
        .unwrap_or_default();
    assert!(victim_row.contains("killed (signal 9)"), "{table}");
    assert!(
        table.contains(&format!("stopped: navigator 1 (pid {pid}) died: signal 9")),
        "{table}"
    );
    // every process's message log is readable up to where it stopped, and replays identical
    let out = memas_ok(&["replay", d.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.trim_end()
            .ends_with("identical (up to where the logs end)"),
        "{said}"
    );
}

#[test]
fn every_social_mode_gives_the_same_digest_multi_process_and_in_process() {
    for mode in ["none", "memas", "ae", "ptl"] {
        let set = format!("navigator.social={mode}");
        let (l, r) = run_pair(
            &format!("mode-{mode}"),
            &[
                "--missions",
                "120",
                "--set",
                "navigators=6",
                "--set",
                "predators=0",
                "--set",
                &set,
            ],
        );
        let steps = l["steps"].as_u64().unwrap();
        assert!(steps >= 2000, "{mode}: compared only {steps} steps");
        assert_eq!(l["digest"], r["digest"], "{mode}");
        assert_eq!(
            l["success_rate_by_block"], r["success_rate_by_block"],
            "{mode}"
        );
        let served: u64 = l["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["demos_served"].as_u64().unwrap_or(0))
            .sum();
        match mode {
            "memas" | "ae" => assert!(served > 0, "{mode}: no demonstrations"),
            _ => assert_eq!(served, 0, "{mode}"),
        }
        if mode == "ptl" {
            let merged = l["agents"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(|a| a["tuples_merged"].as_u64())
                .sum::<u64>();
            assert!(merged > 0, "ptl: no tuples merged");
        }
    }
}

/// Online opponent models (learnt from the predator moves each navigator observes, used by
/// teachers for their students, and taught by the teachers' demonstrations) keep the
/// lockstep's promise: the same digest and the same
/// prediction accuracy in every process as in one.
#[test]
fn online_opponent_models_give_the_same_digest_multi_process_and_in_process() {
    let (l, r) = run_pair(
        "online",
        &[
            &["--missions", "400", "--seed", "3"],
            memas_tests::ONLINE_ALONE,
            // the teachers' demonstrations also teach the students' online models, and a drift
            // detector watches each predator
            &["--set", "navigator.prediction.teach_models=true"],
            &["--set", "navigator.prediction.online_forget=ddm"],
        ]
        .concat(),
    );
    let steps = l["steps"].as_u64().unwrap();
    assert!(steps >= 2000, "compared only {steps} steps");
    assert_eq!(l["digest"], r["digest"]);
    assert_eq!(l["prediction"], r["prediction"]);
    let p = &l["prediction"];
    assert_eq!(p["skipped_moves"], 0, "{p}");
    assert!(p["observed_moves"].as_u64().unwrap() > 1000, "{p}");
    // the scripted chase predators turn towards the nearest navigator: easy to learn
    let acc = l["prediction_accuracy"].as_f64().unwrap();
    assert!(acc > 50.0, "online accuracy {acc} %");
    let total = |key: &str| -> u64 {
        let agents = l["agents"].as_array().unwrap();
        agents.iter().filter_map(|a| a[key].as_u64()).sum()
    };
    assert!(
        total("demos_served") > 0,
        "no teacher answered with its online model"
    );
    assert!(
        total("taught_moves") > 0,
        "no demonstration taught a student's model"
    );
}

#[test]
fn a_48_agent_launch_runs_under_a_soft_limit_of_1024_open_files() {
    // the world holds ~40 descriptors per agent; each process raises its soft limit
    let d = scratch("nofile");
    let memas = memas_tests::bin("memas");
    let out = Command::new("bash")
        .arg("-c")
        .arg(format!(
            "ulimit -S -n 1024 && exec {} launch --missions 3 --set navigators=24 \
             --set predators=24 --set field.size=34 --set field.mines=48 --out {}",
            memas.display(),
            d.display()
        ))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&d);
    assert_eq!(s["agents"].as_array().unwrap().len(), 48);
    assert!(s["steps"].as_u64().unwrap() >= 3);
}

#[test]
fn no_file_of_a_run_is_writable_by_other_users() {
    use std::os::unix::fs::PermissionsExt;
    let d = scratch("perms");
    let (child, procs) = launch_in_background(&["--missions", "400", "--out", d.to_str().unwrap()]);
    let prefix = procs["prefix"].as_str().unwrap().to_string();
    // once the run is stepping, every file of its prefix exists
    wait_for_mission(&d, 1);
    let mut files = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                files.push(e.path());
            }
        }
    }
    // A file listed may be gone by the time it is checked (iceoryx2 removes its
    // short-lived creation files and a node's tokens as it goes); a file that is gone
    // is writable by no one, so only the files still there are checked, and there must
    // still be many of them.
    let mut checked = 0;
    for f in &files {
        let mode = match std::fs::metadata(f) {
            Ok(m) => m.permissions().mode(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => panic!("{}: {e}", f.display()),
        };
        assert_eq!(mode & 0o022, 0, "{} is {:o}", f.display(), mode & 0o777);
        checked += 1;
    }
    assert!(checked > 20, "only {checked} files of the run still there");
    assert!(child.wait_with_output().unwrap().status.success());
}

#[test]
fn a_run_stopped_and_continued_like_ctrl_z_and_fg_carries_on_to_the_same_digest() {
    // The whole launch — launcher and children, one process group as a shell's job — is
    // stopped for longer than its deadline, then continued: nothing was late, every process
    // was stopped, so the run must finish as if nothing happened (issue 13: nothing lost).
    // The deadline is the default (10 s), so that the run has the margin any run has on a
    // loaded machine (with 4 s, CI's parallel live tests once made a navigator miss it).
    let d = scratch("stopped");
    let args = ["--missions", "300", "--seed", "5"];
    let mut launch = vec!["launch", "--out", d.to_str().unwrap()];
    launch.extend(args);
    let mut job = memas_tests::spawn_job(&launch);
    assert!(memas_tests::wait_for_file(&d.join("processes.json"), 60));
    let procs: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("processes.json")).unwrap()).unwrap();
    let world = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "world")
        .unwrap()["pid"]
        .to_string();
    wait_for_mission(&d, 20);
    job.signal("-STOP");
    std::thread::sleep(Duration::from_secs(20));
    // the world is continued first and waits, awake, for agents still stopped: 1.5 s of
    // its 10 s deadline, not the 21.5 s of the wall clock
    memas_tests::signal(&world, "-CONT");
    std::thread::sleep(Duration::from_millis(1500));
    job.signal("-CONT");
    let (status, err) = wait_exit(&mut job.child, 120);
    assert!(status.success(), "{status:?}: {err}");
    let alone = scratch("stopped-run");
    let mut run = vec!["run", "--out", alone.to_str().unwrap()];
    run.extend(args);
    let out = memas(&run);
    assert!(out.status.success());
    assert_eq!(summary(&d)["digest"], summary(&alone)["digest"]);
}

#[test]
fn the_largest_seed_runs_and_both_transports_agree_on_it() {
    // a seed is any u64; TOML's integers stop at i64::MAX (issue 13)
    let (l, r) = run_pair(
        "bigseed",
        &["--missions", "20", "--seed", "18446744073709551615"],
    );
    assert_eq!(l["seed"].as_u64(), Some(u64::MAX));
    assert_eq!(l["digest"], r["digest"]);
    assert_ne!(
        l["digest"],
        run_pair("smallseed", &["--missions", "20", "--seed", "1"]).0["digest"]
    );
}
