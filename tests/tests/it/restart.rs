//! `on_agent_crash = "restart"` (issue 7): a process of a live run killed with SIGKILL, the
//! launcher starts every process again from the last complete set of checkpoints, and the
//! run ends with the digest of a run that was never interrupted. With no restart left, the
//! run stops with exit 3 naming the dead process; so does the default policy, `stop`, leaving
//! nothing running and no shared memory behind.

use std::process::Command;

use memas_tests::{
    alive, launch_in_background, memas_ok, scratch, shm_entries, summary, wait_for_mission,
};

const MISSIONS: &str = "600";

fn kill9(pid: u64) {
    assert!(Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .unwrap()
        .success());
}

/// Launch with restarts and checkpoints every 50 missions, kill `victim` after mission 120,
/// and return the launcher's output and the run folder.
fn kill_mid_run(
    name: &str,
    victim: &str,
    extra: &[&str],
    launch_only: &[&str],
) -> (std::process::Output, std::path::PathBuf) {
    let d = scratch(name);
    let mut args = vec![
        "--missions",
        MISSIONS,
        "--set",
        "on_agent_crash=restart",
        "--set",
        "runtime.checkpoint_every=50",
    ];
    args.extend_from_slice(extra);
    args.extend_from_slice(launch_only);
    args.extend(["--out", d.to_str().unwrap()]);
    let (child, procs) = launch_in_background(&args);
    wait_for_mission(&d, 120);
    let pid = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == victim)
        .unwrap()["pid"]
        .as_u64()
        .unwrap();
    kill9(pid);
    (child.wait_with_output().unwrap(), d)
}

fn restarted_with_the_same_digest(name: &str, victim: &str, extra: &[&str]) {
    restarted_over(name, victim, extra, &[]);
}

/// [`restarted_with_the_same_digest`], with flags of the launch only (`--hosts`).
fn restarted_over(name: &str, victim: &str, extra: &[&str], launch_only: &[&str]) {
    let (out, d) = kill_mid_run(name, victim, extra, launch_only);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("restarting every process from the checkpoint of mission"),
        "{err}"
    );
    let procs: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("processes.json")).unwrap()).unwrap();
    assert_eq!(procs["restarts"], 1);
    let s = summary(&d);
    assert_eq!(s["missions"].as_u64(), Some(MISSIONS.parse().unwrap()));
    let r = scratch(&format!("{name}-uninterrupted"));
    let mut args = vec!["run", "--missions", MISSIONS, "--out", r.to_str().unwrap()];
    args.extend_from_slice(extra);
    memas_ok(&args);
    let u = summary(&r);
    assert_eq!(s["digest"], u["digest"], "{err}");
    assert_eq!(s["prediction"], u["prediction"]);
    assert_eq!(s["steps"], u["steps"]);
    assert_eq!(s["success_rate_by_block"], u["success_rate_by_block"]);
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_dir_all(&r);
}

#[test]
fn a_killed_navigator_is_restarted_and_the_digest_is_unchanged() {
    restarted_with_the_same_digest("restart-navigator", "navigator-1", &[]);
}

/// The online opponent model is part of a navigator's checkpoint.
#[test]
fn a_killed_navigator_with_an_online_model_is_restarted_and_the_digest_is_unchanged() {
    restarted_with_the_same_digest("restart-online", "navigator-0", memas_tests::ONLINE_ALONE);
}

#[test]
fn a_killed_predator_is_restarted_and_the_digest_is_unchanged() {
    restarted_with_the_same_digest("restart-predator", "predator-0", &[]);
}

/// Over two domains bridged by zenoh (issue 15): every host's processes, bridges too, start
/// again from the checkpoints.
#[test]
fn a_killed_predator_on_the_second_host_is_restarted_and_the_digest_is_unchanged() {
    let hosts = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../launch/hosts/two-local.toml"
    );
    restarted_over("restart-hosts", "predator-1", &[], &["--hosts", hosts]);
}

#[test]
fn a_killed_world_is_restarted_and_the_digest_is_unchanged() {
    restarted_with_the_same_digest("restart-world", "world", &[]);
}

#[test]
fn with_no_restart_left_the_run_stops_with_exit_3() {
    let (out, d) = kill_mid_run(
        "restart-none",
        "navigator-2",
        &["--set", "max_restarts=0"],
        &[],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("navigator 2") && last.contains("max_restarts = 0"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// With the default policy (`stop`): exit 3, the message names the dead process and its pid,
/// nothing of the run is left running and no `/dev/shm` entry of the run remains.
fn stopped_naming(name: &str, victim: &str, named: &str) {
    let d = scratch(name);
    let (child, procs) =
        launch_in_background(&["--missions", "1000000", "--out", d.to_str().unwrap()]);
    let prefix = procs["prefix"].as_str().unwrap().to_string();
    let list = procs["processes"].as_array().unwrap().clone();
    wait_for_mission(&d, 5);
    let pid = list.iter().find(|p| p["name"] == victim).unwrap()["pid"]
        .as_u64()
        .unwrap();
    kill9(pid);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.starts_with("error: ") && last.contains(named) && last.contains(&pid.to_string()),
        "{err}"
    );
    for p in &list {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(shm_entries(&prefix), Vec::<String>::new());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_killed_predator_stops_the_run_with_exit_3_naming_it() {
    stopped_naming("stop-predator", "predator-2", "predator 2");
}

#[test]
fn a_killed_world_stops_the_run_with_exit_3_naming_it() {
    stopped_naming("stop-world", "world", "world");
}

/// A host started by its own command (`memas join`): its share stops, and starts again from
/// the checkpoints in its own folder, which its join reports.
#[test]
fn a_killed_predator_on_a_joined_host_is_restarted_and_the_digest_is_unchanged() {
    let share = scratch("restart-joined-share");
    let hosts = memas_tests::hosts::joined_hosts_file(
        "restart-joined",
        "127.0.0.1",
        &memas_tests::hosts::join_in(&share),
    );
    restarted_over(
        "restart-joined",
        "predator-1",
        &[],
        &["--hosts", hosts.to_str().unwrap()],
    );
    assert!(
        share.join("ckpt").exists(),
        "the share's checkpoints are in its own folder"
    );
}
