//! `memas launch --record` and `memas replay`: a recorded multi-process run replays
//! identical in one process; a cut log is recovered with its dropped bytes counted; a flipped
//! byte is a mismatch at the mission and step of the frame it hit.

use std::path::Path;

use memas_bus::decode_header;
use memas_bus::record::read_log;
use memas_tests::{memas, memas_ok, scratch, summary};

fn copy_run(from: &Path, to: &Path) {
    for sub in ["config", "record"] {
        std::fs::create_dir_all(to.join(sub)).unwrap();
        for e in std::fs::read_dir(from.join(sub)).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join(sub).join(e.file_name())).unwrap();
        }
    }
    std::fs::copy(from.join("summary.json"), to.join("summary.json")).unwrap();
}

/// The number that follows the word `word` in `text`.
fn number_after(text: &str, word: &str) -> u64 {
    text.split_whitespace()
        .skip_while(|w| *w != word)
        .nth(1)
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no number after {word:?} in {text}"))
}

/// Byte offset of frame `k`'s body in a log file, and the frame's (mission, step).
fn body_offset(log: &[u8], k: usize) -> (usize, u64, u32) {
    let parsed = read_log(log).unwrap();
    let text = u32::from_le_bytes(log[8..12].try_into().unwrap()) as usize;
    let mut at = 12 + text;
    for (_, f) in &parsed.frames[..k] {
        at += 4 + 5 + f.len();
    }
    let h = decode_header(&parsed.frames[k].1).unwrap();
    (at + 4 + 5 + memas_bus::codec::HEADER_LEN, h.mission, h.step)
}

#[test]
fn a_recorded_launch_replays_identical_and_a_damaged_log_is_caught() {
    let d = scratch("replay");
    let run = d.join("run");
    memas_ok(&[
        "launch",
        "--missions",
        "40",
        "--set",
        "navigators=3",
        "--record",
        "--out",
        run.to_str().unwrap(),
    ]);
    let steps = summary(&run)["steps"].as_u64().unwrap();
    assert!(steps >= 100, "only {steps} steps recorded");

    let out = memas_ok(&["replay", run.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.trim_end().ends_with("identical"), "{said}");
    for m in ["success_rate_by_block", "steps", "f2_nodes"] {
        assert!(
            said.contains(&format!("{m} from the log")) && !said.contains("DIFFERS"),
            "{said}"
        );
    }
    let frames = number_after(&said, "missions:");
    assert!(
        frames > 2 * steps,
        "{frames} frames compared for {steps} steps"
    );

    // a log cut by hand: its whole records are kept, the dropped bytes said
    let cut = d.join("cut");
    copy_run(&run, &cut);
    let log = cut.join("record").join("navigator-1.log");
    let len = std::fs::metadata(&log).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&log).unwrap();
    f.set_len(len - 7).unwrap();
    let out = memas_ok(&["replay", cut.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("navigator-1.log: truncated tail recovered"),
        "{said}"
    );
    let dropped = number_after(&said, "kept,");
    let orig =
        read_log(&std::fs::read(run.join("record").join("navigator-1.log")).unwrap()).unwrap();
    let record = 4 + 5 + orig.frames.last().unwrap().1.len() as u64;
    assert_eq!(dropped, record - 7, "{said}");

    // the world's log cut a third of the way from its end: the replay ends where it does,
    // and the other, whole logs going further are no mismatch (issue 13: it blamed
    // navigator-0's healthy log)
    let wcut = d.join("world-cut");
    copy_run(&run, &wcut);
    let wl = wcut.join("record").join("world.log");
    let len = std::fs::metadata(&wl).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&wl).unwrap();
    f.set_len(len * 2 / 3).unwrap();
    let out = memas(&["replay", wcut.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.contains("world.log: truncated tail recovered"),
        "{said}"
    );
    assert!(
        said.trim_end()
            .ends_with("identical (up to where the logs end)"),
        "{said}"
    );

    // a flipped byte in the body of one of the world's frames, two thirds in
    let flip = d.join("flip");
    copy_run(&run, &flip);
    let wl = flip.join("record").join("world.log");
    let mut bytes = std::fs::read(&wl).unwrap();
    let n = read_log(&bytes).unwrap().frames.len();
    let k = (2 * n / 3..n)
        .find(|&k| {
            let f = &read_log(&bytes).unwrap().frames[k];
            matches!(f.0, memas_bus::Topic::Obs(_)) && f.1.len() > 60
        })
        .unwrap();
    let (at, mission, step) = body_offset(&bytes, k);
    bytes[at + 3] ^= 0x10;
    std::fs::write(&wl, &bytes).unwrap();
    let out = memas(&["replay", flip.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(4));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!(
            "mission {mission}, step {step}, service sim/agent/"
        )),
        "mission {mission} step {step}: {err}"
    );
    assert!(err.contains("published by world"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_in_process_recording_replays_identical() {
    let d = scratch("replay-run");
    memas_ok(&[
        "run",
        "--missions",
        "30",
        "--record",
        "--out",
        d.to_str().unwrap(),
    ]);
    let out = memas_ok(&["replay", d.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(said.trim_end().ends_with("identical"), "{said}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_run_without_logs_is_refused_naming_the_file() {
    let d = scratch("replay-none");
    memas_ok(&["run", "--missions", "2", "--out", d.to_str().unwrap()]);
    let out = memas(&["replay", d.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("world.log") && err.contains("--record"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
