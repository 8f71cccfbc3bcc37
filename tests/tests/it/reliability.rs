//! Crash safety of written files (issue 7): a write interrupted by a crash leaves the previous
//! file intact. The crash is the `MEMAS_FAILPOINT` fault injection of `bus/src/files.rs`: the
//! process aborts halfway through writing the temp file.

use std::process::Command;

use memas_tests::{bin, memas_ok, scratch};

fn crashing(failpoint: &str, args: &[&str]) -> std::process::Output {
    Command::new(bin("memas"))
        .env("MEMAS_FAILPOINT", format!("write_atomic:{failpoint}"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn a_summary_write_interrupted_by_a_crash_leaves_the_previous_summary() {
    // an experiment rewrites its summary each time it is called on its folder (a launch's
    // folder holds one run and is never written twice): one seed, then two, crashing
    let d = scratch("failpoint-summary");
    let out = d.to_str().unwrap();
    let args = |seeds: &'static str| {
        [
            "experiment",
            "fig4",
            "--in-process",
            "--seeds",
            seeds,
            "--missions",
            "3",
            "--out",
            out,
        ]
    };
    memas_ok(&args("1"));
    let before = std::fs::read(d.join("summary.json")).unwrap();
    let o = crashing("summary.json", &args("2"));
    assert!(!o.status.success(), "the failpoint did not fire");
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(o.status.signal(), Some(libc_sigabrt()), "{:?}", o.status);
    assert_eq!(std::fs::read(d.join("summary.json")).unwrap(), before);
    let s: serde_json::Value = serde_json::from_slice(&before).unwrap();
    assert_eq!(s["seeds"].as_array().map(Vec::len), Some(1), "{s}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_checkpoint_write_interrupted_by_a_crash_leaves_the_previous_checkpoint() {
    let d = scratch("failpoint-ckpt");
    let out = d.to_str().unwrap();
    let args = [
        "train-predators",
        "--missions",
        "20",
        "--record-missions",
        "5",
        "--in-process",
        "--out",
        out,
    ];
    memas_ok(&args);
    let before = std::fs::read(d.join("predator-0.ckpt")).unwrap();
    // another seed: the set is made again, and the crash hits its first checkpoint
    let mut again = args.to_vec();
    again.extend(["--seed", "2"]);
    let o = crashing("predator-0.ckpt", &again);
    assert!(!o.status.success(), "the failpoint did not fire");
    assert_eq!(std::fs::read(d.join("predator-0.ckpt")).unwrap(), before);
    // and the file that survived still loads: a run that uses it starts
    memas_ok(&[
        "run",
        "--missions",
        "2",
        "--set",
        "predator.policy=frozen",
        "--set",
        &format!("predator.checkpoints={out}"),
        "--out",
        d.join("use").to_str().unwrap(),
    ]);
    let _ = std::fs::remove_dir_all(&d);
}

fn libc_sigabrt() -> i32 {
    6
}
