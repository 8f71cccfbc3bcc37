//! A new user's first hour (issue 34): a run's reports in blocks of the user's size, the
//! default scenario's banner saying what to expect of it, and a finished run extended to more
//! missions.

use memas_tests::{memas, memas_ok, scratch, summary};

/// `--block N` (the scenario's `block`) sets what a run reports per block — the summary,
/// blocks.csv, the final line — and changes nothing of the run itself (issue 34); the default
/// scenario's banner says what it is and what to expect of it, and only the default's does.
#[test]
fn a_block_changes_the_reports_and_not_the_run_and_the_default_says_what_to_expect() {
    let d = scratch("block");
    let run = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut a = vec!["run", "--missions", "20", "--out", out.to_str().unwrap()];
        a.extend_from_slice(extra);
        let o = memas_ok(&a);
        (
            summary(&out),
            format!(
                "{}{}",
                String::from_utf8_lossy(&o.stderr),
                String::from_utf8_lossy(&o.stdout)
            ),
            out,
        )
    };
    let (hundred, said, _) = run("hundred", &[]);
    let (five, said5, out5) = run("five", &["--block", "5"]);
    assert_eq!(five["digest"], hundred["digest"]);
    assert_eq!(
        (hundred["block"].as_u64(), five["block"].as_u64()),
        (Some(100), Some(5))
    );
    assert_eq!(
        hundred["success_rate_by_block"].as_array().unwrap().len(),
        1
    );
    assert_eq!(five["success_rate_by_block"].as_array().unwrap().len(), 4);
    let csv = std::fs::read_to_string(out5.join("blocks.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4, "{csv}");
    assert!(said5.contains("(the last 5 missions:"), "{said5}");
    assert!(said.contains("(the last 20 missions:"), "{said}");
    for s in [&said, &said5] {
        assert!(s.contains("the default scenario: a 12×12 minefield"), "{s}");
        assert!(
            s.contains("After 300 missions expect 4–10 % success"),
            "{s}"
        );
    }
    let (_, other, _) = run("other", &["--set", "field.mines=5"]);
    assert!(!other.contains("the default scenario"), "{other}");
    let bad = memas(&[
        "run",
        "--block",
        "0",
        "--out",
        d.join("zero").to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("block: must be at least 1"));
}

/// `memas launch --resume RUN_DIR --missions M` extends a finished run to M missions, to the
/// digest, blocks and outcomes of a run of M missions from the start (issue 34); without
/// `--missions` a finished run is refused, and an `M` that would not extend it too.
#[test]
fn resume_with_missions_extends_a_finished_run_to_the_digest_of_the_longer_run() {
    let d = scratch("extend");
    let out = d.to_str().unwrap();
    memas_ok(&["launch", "--missions", "200", "--seed", "4", "--out", out]);
    assert_eq!(summary(&d)["missions"], 200);
    for (extra, says) in [
        (&[][..], "this run is finished (200 missions)"),
        (&["--missions", "200"][..], "--missions only extends"),
        (&["--missions", "150"][..], "--missions only extends"),
        (
            &["--missions", "300", "--seed", "4"][..],
            "no CONFIG, --seed",
        ),
    ] {
        let mut a = vec!["launch", "--resume", out];
        a.extend_from_slice(extra);
        let o = memas(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(says), "{extra:?}: {err}");
        assert_eq!(summary(&d)["missions"], 200, "{extra:?} changed the run");
    }
    let o = memas_ok(&["launch", "--resume", out, "--missions", "300"]);
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(
        said.contains("300 missions") && said.contains("resumed at mission"),
        "{said}"
    );
    let longer = scratch("extend-longer");
    memas_ok(&[
        "run",
        "--missions",
        "300",
        "--seed",
        "4",
        "--out",
        longer.to_str().unwrap(),
    ]);
    let (a, b) = (summary(&d), summary(&longer));
    assert_eq!(
        (a["complete"].clone(), a["missions"].clone()),
        (true.into(), 300.into())
    );
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(a["steps"], b["steps"]);
    assert_eq!(a["success_rate_by_block"], b["success_rate_by_block"]);
    let csv = |p: &std::path::Path| std::fs::read_to_string(p.join("blocks.csv")).unwrap();
    assert_eq!(csv(&d), csv(&longer));
}

/// `memas evaluate RUN_DIR`: a launch's navigators as they ended, greedy and frozen, on fresh
/// missions (issue 34): they start from the checkpoint of the run's end, learn nothing (their
/// F2 nodes stay those of the end), ask for no demonstration, and give the same digest in one
/// process and over processes; a run that kept no checkpoint is refused, saying why.
#[test]
fn evaluate_runs_the_learnt_navigators_frozen_on_fresh_missions() {
    let d = scratch("evaluate");
    let run = d.join("run");
    // as many missions as `runtime.checkpoint_every`: no checkpoint of a mission's start, so
    // the end's is the first in ckpt/
    memas_ok(&[
        "launch",
        "--missions",
        "100",
        "--seed",
        "6",
        "--out",
        run.to_str().unwrap(),
    ]);
    let ev = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut a = vec![
            "evaluate",
            run.to_str().unwrap(),
            "--missions",
            "40",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        let o = memas_ok(&a);
        (
            summary(&out),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (one, said) = ev("in-process", &[]);
    assert!(said.contains("at the run's end, mission 100"), "{said}");
    let (many, _) = ev("launched", &["--launch"]);
    assert_eq!(one["digest"], many["digest"]);
    assert_eq!(one["missions"], 40);
    assert_eq!(one["config"]["evaluate"]["mission"], 100);
    assert_eq!(one["config"]["field"]["stream"], "evaluate");
    assert_eq!(one["demos_served"], 0);
    let trained = summary(&run);
    let f2 = |s: &serde_json::Value| -> Vec<serde_json::Value> {
        s["agents"].as_array().unwrap()[..3]
            .iter()
            .map(|a| a["f2_nodes"].clone())
            .collect()
    };
    assert_eq!(
        f2(&one),
        f2(&trained),
        "the navigators learnt while evaluated"
    );
    // read from the checkpoint of the run's end, a file no restart or resumption reads
    assert!(run.join("ckpt/navigator-0-end-00000100.ckpt").is_file());
    // an evaluation stopped and resumed from its own checkpoints stays frozen: the digest and
    // F2 nodes of one never stopped
    let long = |out: &std::path::Path| {
        vec![
            "evaluate".to_string(),
            run.display().to_string(),
            "--missions".into(),
            "3000".into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let whole = d.join("whole");
    let args = long(&whole);
    memas_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let stopped = d.join("stopped");
    let mut args = long(&stopped);
    args.push("--launch".into());
    let mut job = memas_tests::spawn_job(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(memas_tests::wait_for_file(
        &stopped.join("processes.json"),
        60
    ));
    memas_tests::wait_for_mission(&stopped, 400);
    job.signal("-INT");
    let (st, err) = memas_tests::wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
    let resumed = memas_ok(&["launch", "--resume", stopped.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&resumed.stderr);
    assert!(said.contains("resumed at mission"), "{said}");
    let (a, b) = (summary(&stopped), summary(&whole));
    assert_eq!(a["digest"], b["digest"]);
    assert_eq!(f2(&a), f2(&trained), "a resumed evaluation learnt");
    // a run in one process keeps no checkpoint to evaluate
    let inproc = d.join("in-one");
    memas_ok(&["run", "--missions", "5", "--out", inproc.to_str().unwrap()]);
    let o = memas(&[
        "evaluate",
        inproc.to_str().unwrap(),
        "--out",
        d.join("no").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no checkpoint of its navigators"), "{err}");
    assert!(!d.join("no").exists());
}

/// `memas top` on a terminal quits on `q`, and gives the terminal back as it found it (line
/// editing and echo on): run under `script`, which gives it a terminal of its own (issue 34).
#[test]
fn top_quits_on_q_and_gives_the_terminal_back() {
    use std::io::Write;
    let d = scratch("top-q");
    let out = d.join("run");
    let mut job = memas_tests::spawn_job(&[
        "launch",
        "--missions",
        "1000000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(memas_tests::wait_for_file(&out.join("processes.json"), 60));
    let screen = d.join("screen.txt");
    let cmd = format!(
        "{} top {}; stty -a",
        memas_tests::bin("memas").display(),
        out.display()
    );
    let mut top = std::process::Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::fs::File::create(&screen).unwrap())
        .spawn()
        .expect("`script` (util-linux) runs the view on a terminal of its own");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    // q, and again every half second: a key typed before the view switched the terminal to
    // key-at-a-time waits in the line buffer
    let t0 = std::time::Instant::now();
    let mut typed = std::time::Instant::now() - std::time::Duration::from_secs(1);
    let status = loop {
        if let Some(s) = top.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed().as_secs() > 20 {
            let _ = top.kill();
            panic!("top did not quit on q within 20 s");
        }
        if typed.elapsed() >= std::time::Duration::from_millis(500) {
            let _ = top.stdin.as_mut().unwrap().write_all(b"q");
            typed = std::time::Instant::now();
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let seen = String::from_utf8_lossy(&std::fs::read(&screen).unwrap()).to_string();
    assert!(status.success(), "{seen}");
    assert!(seen.contains("(q quits)"), "{seen}");
    let flags: Vec<&str> = seen.split_whitespace().collect();
    assert!(
        flags.contains(&"icanon") && flags.contains(&"echo"),
        "{seen}"
    );
    job.signal("-INT");
    let (st, err) = memas_tests::wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
}
