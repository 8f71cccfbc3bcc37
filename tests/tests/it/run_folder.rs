//! A run folder is one run, and nothing done is lost (issue 13): a folder in use or holding a
//! run is refused and left as it was; Ctrl-C keeps the blocks done; `--resume` goes on to the
//! digest of a run never stopped; an experiment refuses to redo finished runs silently.

use memas_tests::{
    bin, memas, memas_ok, scratch, spawn_job, summary, tree_digest, wait_exit, wait_for_file,
    wait_for_mission,
};

#[test]
fn a_second_launch_into_a_folder_in_use_is_refused_naming_the_first() {
    let d = scratch("inuse");
    let out = d.to_str().unwrap();
    let mut first = spawn_job(&["launch", "--missions", "1000000", "--out", out]);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    for cmd in ["launch", "run"] {
        for extra in [&[][..], &["--force"][..]] {
            let mut args = vec![cmd, "--missions", "5", "--out", out];
            args.extend(extra);
            let second = memas(&args);
            let err = String::from_utf8_lossy(&second.stderr);
            assert_eq!(second.status.code(), Some(2), "{cmd} {extra:?}: {err}");
            assert!(
                err.contains(&format!("pid {}", first.id())) && err.contains("in use"),
                "{cmd} {extra:?}: {err}"
            );
        }
    }
    first.signal("-INT");
    let (st, err) = wait_exit(&mut first.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
}

/// `--out` into a folder of other files (a user's project, the repository itself) is refused
/// and changes nothing; beside its own scenario file a run may go; `--force` writes beside
/// the files (issue 34: the repository received a run's files).
#[test]
fn a_run_into_a_folder_of_other_files_changes_nothing_unless_forced() {
    let d = scratch("others");
    std::fs::create_dir_all(d.join("src")).unwrap();
    std::fs::write(d.join("README.md"), "mine").unwrap();
    let out = d.to_str().unwrap();
    let before = tree_digest(&d);
    let refused = memas(&["run", "--missions", "5", "--out", out]);
    assert_eq!(refused.status.code(), Some(2));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("holds other files and no run (README.md, src)"),
        "{err}"
    );
    assert_eq!(tree_digest(&d), before, "a refused folder was changed");
    memas_ok(&["run", "--missions", "5", "--force", "--out", out]);
    assert!(d.join("summary.json").exists() && d.join("README.md").exists());
    // a scenario file in a folder of its own: the run may go beside it
    let e = scratch("beside");
    std::fs::create_dir_all(&e).unwrap();
    let sc = e.join("my.toml");
    std::fs::write(&sc, "missions = 5\n").unwrap();
    memas_ok(&["run", sc.to_str().unwrap(), "--out", e.to_str().unwrap()]);
    assert!(e.join("summary.json").exists());
}

#[test]
fn a_launch_into_a_finished_runs_folder_changes_nothing_unless_forced() {
    let d = scratch("finished");
    let out = d.to_str().unwrap();
    let first = memas_ok(&["launch", "--missions", "30", "--seed", "2", "--out", out]);
    // standard error is a pipe here, not a terminal: plain progress lines, not a hidden bar
    let said = String::from_utf8_lossy(&first.stderr);
    assert!(
        said.contains("launch: 15/30 success") && said.contains("launch: 30/30"),
        "{said}"
    );
    let before = tree_digest(&d);
    for args in [
        &["launch", "--missions", "30", "--out", out][..],
        &["run", "--missions", "40", "--out", out][..],
        &["launch", "--resume", out][..],
    ] {
        let again = memas(args);
        let err = String::from_utf8_lossy(&again.stderr);
        assert_eq!(again.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("finished run, seed 2, 30 missions") || err.contains("is finished"),
            "{args:?}: {err}"
        );
        assert_eq!(tree_digest(&d), before, "{args:?} changed the folder");
    }
    let err = String::from_utf8_lossy(&memas(&["launch", "--out", out]).stderr).to_string();
    assert!(
        err.contains("--resume") && err.contains("--force") && err.contains("another --out"),
        "says what to do: {err}"
    );
    memas_ok(&["run", "--missions", "40", "--force", "--out", out]);
    let s = summary(&d);
    assert_eq!(s["command"], "run");
    assert_eq!(s["missions"], 40);
    assert!(
        !d.join("processes.json").exists(),
        "the old run's files are gone"
    );
    // a stopped run that was recorded cannot be resumed: its logs would not replay
    let mut stopped = s.clone();
    stopped["complete"] = false.into();
    std::fs::write(d.join("summary.json"), stopped.to_string()).unwrap();
    std::fs::create_dir_all(d.join("record")).unwrap();
    let again = memas(&["launch", "--resume", out]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(2), "{err}");
    assert!(err.contains("a recorded run cannot be resumed"), "{err}");
    // seeds that would pass u64::MAX are refused before anything runs
    let big = memas(&[
        "experiment",
        "fig4",
        "--seed",
        "18446744073709551000",
        "--out",
        out,
    ]);
    assert_eq!(big.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&big.stderr).contains("would pass"));
}

#[test]
fn ctrl_c_keeps_the_blocks_done_and_resume_gives_the_digest_of_a_run_never_stopped() {
    let d = scratch("ctrlc");
    let out = d.to_str().unwrap();
    let run = ["--missions", "2000", "--seed", "11"];
    let mut args = vec!["launch", "--set", "runtime.status_ms=20", "--out", out];
    args.extend(run);
    let mut job = spawn_job(&args);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    wait_for_mission(&d, 500);
    job.signal("-INT");
    let (st, err) = wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "says how to go on: {err}");
    let s = summary(&d);
    assert_eq!(s["complete"], false, "{s}");
    assert!(
        s["stopped_by"].as_str().unwrap().contains("interrupted"),
        "{s}"
    );
    let done = s["missions"].as_u64().unwrap();
    assert!((500..2000).contains(&done), "{done} missions done");
    let blocks = s["success_rate_by_block"].as_array().unwrap().len() as u64;
    assert_eq!(blocks, done / 100, "the finished blocks, and only those");
    let csv = std::fs::read_to_string(d.join("blocks.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, 1 + blocks, "{csv}");
    // nothing of the run is left running
    let procs: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("processes.json")).unwrap()).unwrap();
    for p in procs["processes"].as_array().unwrap() {
        assert!(
            !memas_tests::alive(p["pid"].as_u64().unwrap()),
            "{} survived",
            p["name"]
        );
    }
    let resumed = memas_ok(&["launch", "--resume", out]);
    let said = String::from_utf8_lossy(&resumed.stderr);
    assert!(said.contains("resumed at mission"), "{said}");
    let alone = scratch("ctrlc-alone");
    let mut args = vec!["run", "--out", alone.to_str().unwrap()];
    args.extend(run);
    memas_ok(&args);
    let (a, b) = (summary(&d), summary(&alone));
    assert_eq!(a["complete"], true);
    assert_eq!(a["steps"], b["steps"]);
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(a["success_rate_by_block"], b["success_rate_by_block"]);
    let csv = std::fs::read_to_string(d.join("blocks.csv")).unwrap();
    assert_eq!(
        csv,
        std::fs::read_to_string(alone.join("blocks.csv")).unwrap()
    );
}

#[test]
fn an_experiment_with_a_changed_config_lists_the_runs_it_would_redo_and_changes_nothing() {
    let d = scratch("exp-changed");
    let out = d.to_str().unwrap();
    let base = [
        "experiment",
        "fig4",
        "--in-process",
        "--seeds",
        "2",
        "--jobs",
        "1",
    ];
    let with = |extra: &[&'static str]| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend(["--out", out]);
        a.extend(extra);
        a
    };
    memas_ok(&with(&["--missions", "20"]));
    let before = tree_digest(&d);
    let changed = memas(&with(&["--missions", "30"]));
    let err = String::from_utf8_lossy(&changed.stderr);
    assert_eq!(changed.status.code(), Some(2), "{err}");
    assert!(
        err.contains("seed-1: missions: 20 → 30")
            && err.contains("seed-2")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        tree_digest(&d),
        before,
        "a refused experiment changed its folder"
    );
    // the same config again: every run is reused, nothing redone
    memas_ok(&with(&["--missions", "20"]));
    let runs = std::fs::read_dir(d.join("runs"))
        .unwrap()
        .flatten()
        .flat_map(|m| std::fs::read_dir(m.path()).unwrap().flatten())
        .filter(|r| r.path().join("done.json").exists())
        .count();
    assert!(runs >= 2);
    assert_eq!(summary(&d)["resumed_runs"], runs);
    memas_ok(&with(&["--missions", "30", "--force"]));
    assert_eq!(summary(&d)["missions"], 30);
}

/// `RUST_LOG=debug` shows each process's protocol events at a rate a person can read: the
/// world's hellos, start barrier, blocks and byes; an agent's hello, first observation, blocks
/// and shutdown — a few lines a block, none a step (issue 34: it added nothing).
#[test]
fn rust_log_debug_shows_the_protocol_at_a_rate_a_person_can_read() {
    let d = scratch("debug-log");
    let out = std::process::Command::new(bin("memas"))
        .env("RUST_LOG", "debug")
        .args(["launch", "--missions", "200", "--out", d.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = |n: &str| std::fs::read_to_string(d.join("logs").join(format!("{n}.log"))).unwrap();
    let (world, nav) = (log("world"), log("navigator-0"));
    for said in [
        "hello from navigator-0",
        "hello from predator-0",
        "start barrier passed",
        "mission 100: the last 100 missions",
        "every agent said bye",
    ] {
        assert!(
            world.contains(said),
            "{said:?} not in the world's log:\n{world}"
        );
    }
    for said in [
        "hello sent",
        "first observation",
        "mission 100: fitness",
        "shutdown at mission 200",
    ] {
        assert!(
            nav.contains(said),
            "{said:?} not in navigator-0's log:\n{nav}"
        );
    }
    // ours, not iceoryx2's: a few lines a block
    let ours = |t: &str| t.lines().filter(|l| l.contains("memas_")).count();
    assert!(ours(&world) < 40, "{} lines:\n{world}", ours(&world));
    assert!(ours(&nav) < 40, "{} lines:\n{nav}", ours(&nav));
}

#[test]
fn runs_logs_echo_hz_and_stop_on_a_live_run() {
    let d = scratch("stop");
    let out = d.to_str().unwrap();
    let mut job = spawn_job(&[
        "launch",
        "--missions",
        "1000000",
        "--set",
        "runtime.status_ms=20",
        "--out",
        out,
    ]);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    wait_for_mission(&d, 5);
    let text = |o: std::process::Output| String::from_utf8_lossy(&o.stdout).to_string();
    let runs = text(memas_ok(&["runs", out]));
    assert!(
        runs.contains(&format!("running (pid {})", job.id())),
        "{runs}"
    );
    let one = text(memas_ok(&["logs", out, "navigator-1"]));
    assert!(one.contains("navigator-1 started: pid"), "{one}");
    assert!(!one.contains("world started"), "{one}");
    let all = text(memas_ok(&["logs", out]));
    assert!(
        all.starts_with("==> world <==") && all.contains("==> predator-2 <=="),
        "{all}"
    );
    let bad = memas(&["logs", out, "navigator-9"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("navigator-0, navigator-1"));
    // a live service, decoded, and its rate
    let echo = text(memas_ok(&["echo", out, "sim/agent/0/act", "--count", "3"]));
    let lines: Vec<&str> = echo.lines().collect();
    assert_eq!(lines.len(), 3, "{echo}");
    assert!(
        lines
            .iter()
            .all(|l| l.starts_with("mission ") && l.contains("sender 0 act: {\"Act\"")),
        "{echo}"
    );
    let hz = text(memas_ok(&["hz", out, "sim/agent/1/obs", "--seconds", "1"]));
    let rate: f64 = hz
        .split_whitespace()
        .nth(1)
        .and_then(|r| r.parse().ok())
        .unwrap_or(0.0);
    assert!(rate > 10.0 && hz.contains("frames/s"), "{hz}");
    // the live graph: every process, and each service with who is on it and its rate
    let picture = scratch("stop-graph").join("graph.svg");
    let g = text(memas_ok(&[
        "graph",
        out,
        "--seconds",
        "1",
        "--out",
        picture.to_str().unwrap(),
    ]));
    for p in ["world", "navigator-0", "predator-2", "launcher"] {
        assert!(
            g.lines()
                .any(|l| l.trim_start().starts_with(&format!("{p} "))),
            "{p}: {g}"
        );
    }
    let obs = g
        .lines()
        .find(|l| l.starts_with("sim/agent/0/obs "))
        .unwrap_or("");
    assert!(obs.ends_with("world -> navigator-0"), "{g}");
    let rate: f64 = obs
        .split_whitespace()
        .nth(1)
        .and_then(|r| r.parse().ok())
        .unwrap_or(0.0);
    assert!(rate > 10.0, "{g}");
    let demo = g
        .lines()
        .find(|l| l.starts_with("sim/agent/1/demo_req "))
        .unwrap_or("");
    assert!(
        demo.ends_with("navigator-0, navigator-2 -> navigator-1"),
        "{g}"
    );
    let svg = std::fs::read_to_string(&picture).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("sim/agent/0/obs"),
        "{svg:.200}"
    );
    let stopped = text(memas_ok(&["stop", out]));
    assert!(stopped.contains("stopped after"), "{stopped}");
    let (st, err) = wait_exit(&mut job.child, 30);
    assert_eq!(st.code(), Some(130), "{err}");
    assert_eq!(summary(&d)["complete"], false);
    let world = text(memas_ok(&["logs", out, "world"]));
    assert!(world.contains("world interrupted: mission"), "{world}");
    let runs = text(memas_ok(&["runs", out]));
    assert!(runs.contains("stopped"), "{runs}");
    let ps = text(memas_ok(&["ps", out]));
    assert!(ps.contains("stopped: interrupted"), "{ps}");
    let rows = ps
        .lines()
        .filter(|l| !l.starts_with("stopped:") && l.contains(" interrupted "))
        .count();
    assert_eq!(rows, 7, "{ps}");
    let again = memas(&["stop", out]);
    assert_eq!(again.status.code(), Some(2));
}

#[test]
fn an_experiment_with_predators_given_by_a_relative_path_resumes_its_runs() {
    // the scenarios name a predator set by its canonical path; the check of finished runs
    // must name it so too, or every resume from a relative --predators is refused
    let d = scratch("exp-relative");
    let args = [
        "experiment",
        "fig5",
        "--in-process",
        "--seeds",
        "1",
        "--missions",
        "20",
        "--train-missions",
        "20",
        "--record-missions",
        "5",
        "--predators",
        "sets",
        "--make-predators",
        "--out",
        "out",
    ];
    let run = || {
        std::process::Command::new(memas_tests::bin("memas"))
            .args(args)
            .current_dir(&d)
            .output()
            .unwrap()
    };
    let first = run();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let again = run();
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{err}");
    assert!(err.contains("resumed"), "{err}");
}

#[test]
fn an_experiment_run_interrupted_half_way_goes_on_from_its_checkpoints_to_the_same_digest() {
    // issue 13: "an experiment continues unfinished runs from their checkpoints" — the
    // multi-process run is stopped by Ctrl-C half-way; the same command again resumes it
    // (not from mission 0) and ends where a run never stopped ends
    let d = scratch("exp-ctrlc");
    let out = d.to_str().unwrap();
    let args = |out: &str, in_process: bool| {
        let mut a = vec![
            "experiment",
            "fig4",
            "--only",
            "memas",
            "--seeds",
            "1",
            "--missions",
            "2000",
            "--out",
        ];
        a.push(out);
        if in_process {
            a.push("--in-process");
        }
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let first = args(out, false);
    let first: Vec<&str> = first.iter().map(String::as_str).collect();
    let mut job = spawn_job(&first);
    let run = d.join("runs").join("memas").join("seed-1");
    assert!(wait_for_file(&run.join("processes.json"), 60));
    wait_for_mission(&run, 500);
    job.signal("-INT");
    let (st, err) = wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(
        !run.join("done.json").exists(),
        "an interrupted run is not done"
    );
    let again = memas_ok(&first);
    let said = String::from_utf8_lossy(&again.stderr);
    assert!(said.contains("resumed at mission"), "{said}");
    let alone = scratch("exp-ctrlc-alone");
    let second = args(alone.to_str().unwrap(), true);
    memas_ok(&second.iter().map(String::as_str).collect::<Vec<_>>());
    let (a, b) = (summary(&d), summary(&alone));
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(a["success_rate_by_block"], b["success_rate_by_block"]);
    assert!(run.join("done.json").exists());
}

#[test]
fn ctrl_c_stops_an_in_process_experiment_cleanly_and_keeps_its_finished_runs() {
    let d = scratch("exp-ctrlc-inproc");
    let out = d.to_str().unwrap();
    let args = [
        "experiment",
        "fig4",
        "--only",
        "conv",
        "--seeds",
        "2",
        "--jobs",
        "1",
        "--missions",
        "1500",
        "--in-process",
        "--out",
        out,
    ];
    let mut job = spawn_job(&args);
    let runs = d.join("runs").join("conv");
    // Ctrl-C while the second seed runs, the first finished
    assert!(wait_for_file(&runs.join("seed-1").join("done.json"), 120));
    job.signal("-INT");
    let (st, err) = wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
    assert!(
        err.contains("1 run(s) of this command finished and are kept")
            && err.contains("the same command goes on"),
        "{err}"
    );
    assert!(runs.join("seed-1").join("done.json").exists());
    assert!(!runs.join("seed-2").join("done.json").exists());
    assert!(
        !d.join("summary.json").exists(),
        "no summary of runs not done"
    );
    // the same command goes on: the finished run is kept, the other one done
    let again = memas_ok(&args);
    let said = String::from_utf8_lossy(&again.stderr);
    assert!(said.contains("resumed 1 finished run(s)"), "{said}");
    assert!(runs.join("seed-2").join("done.json").exists());
}

#[test]
fn a_process_of_a_run_that_gets_ctrl_c_while_it_starts_still_ends_by_itself() {
    // Ctrl-C reaches the whole job at once, also a process still starting (reading its run
    // key, its models, its checkpoint). It must not die of the signal half-made: the launcher
    // would see a crash (exit 3) where the user stopped the run (issue 13's exit 130).
    use std::io::Write;
    let d = scratch("early-ctrl-c");
    for role in ["world", "navigator", "predator"] {
        let mut child = std::process::Command::new(memas_tests::bin(role))
            .args(["--scenario", d.join("none.toml").to_str().unwrap()])
            .args(["--run-id", "0123456789ab", "--iox-config", "none.toml"])
            .args(if role == "world" {
                ["--result", "none.json"]
            } else {
                ["--index", "0"]
            })
            .stdin(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // blocked on reading its run key, the first thing it reads after starting
        let wchan = format!("/proc/{}/wchan", child.id());
        let t0 = std::time::Instant::now();
        while !std::fs::read_to_string(&wchan).is_ok_and(|w| w.contains("pipe_read")) {
            if child.try_wait().unwrap().is_some() {
                panic!(
                    "{role} ended before reading its key: {:?}",
                    wait_exit(&mut child, 1)
                );
            }
            assert!(t0.elapsed().as_secs() < 30, "{role} never read its key");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        memas_tests::signal(&child.id().to_string(), "-INT");
        std::thread::sleep(std::time::Duration::from_millis(100));
        assert!(
            child.try_wait().unwrap().is_none(),
            "{role} died of the SIGINT"
        );
        // the key it then reads is no key: it ends with an error of its own, not the signal
        let mut input = child.stdin.take().unwrap();
        input.write_all(b"not a key\n").unwrap();
        drop(input);
        let (st, err) = wait_exit(&mut child, 30);
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(st.signal(), None, "{role}: {err}");
        assert!(err.contains("key"), "{role}: {err}");
    }
}
