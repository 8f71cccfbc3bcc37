//! A launcher killed with SIGKILL (it cannot clean up): no process of its run survives, and
//! the next launch removes the dead run's iceoryx2 files and says so. In its own test binary,
//! because any launch cleans every dead run: a launch of a parallel test would do it first.

use std::time::{Duration, Instant};

use memas_tests::{alive, launch_in_background, memas_ok, scratch, shm_entries};

#[test]
fn a_sigkilled_launcher_takes_its_processes_along_and_the_next_launch_cleans_up() {
    let d = scratch("sigkill");
    let (mut child, procs) =
        launch_in_background(&["--missions", "1000000", "--out", d.to_str().unwrap()]);
    let prefix = procs["prefix"].as_str().unwrap().to_string();
    let run_id = procs["run_id"].as_str().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap(); // SIGKILL: the launcher cannot clean up
    child.wait().unwrap();
    let pids: Vec<u64> = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["pid"].as_u64().unwrap())
        .collect();
    let t0 = Instant::now();
    while pids.iter().any(|p| alive(*p)) && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    for p in &pids {
        assert!(!alive(*p), "pid {p} outlived its launcher");
    }
    // whatever the dead run left in /dev/shm is removed by the next launch once it is older
    // than the start-up guard (3 s), and reported
    let left = shm_entries(&prefix).len();
    std::thread::sleep(Duration::from_millis(3500));
    let next = scratch("sigkill-next");
    let out = memas_ok(&["launch", "--missions", "5", "--out", next.to_str().unwrap()]);
    if left > 0 {
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(&run_id),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(shm_entries(&prefix), Vec::<String>::new());
}
