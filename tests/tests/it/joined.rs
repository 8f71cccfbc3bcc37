//! A run over hosts whose second host is started by a command of its own (`memas join`, issue
//! 15): from a shell, in a session of its own, and — as root — in a network namespace of its
//! own reached only over a veth pair, with a /dev/shm of its own. Every verdict is a digest
//! against the run in one process, or what is left after a kill, a cut or Ctrl-C.

use memas_tests::hosts::*;
use memas_tests::{
    memas, memas_ok, pid_of, run_summary, scratch, shm_entries, small_predator_set, summary,
    wait_exit, wait_for_file, wait_for_mission,
};

#[test]
fn a_host_started_by_its_own_command_runs_its_share_from_the_ticket_alone() {
    // host b's share started as another machine's would be: through a command of its own (a
    // shell here, ssh there) running `memas join` in a folder the launcher never names, with
    // the run key, the scenario and the predators' networks handed over its standard input
    let p = scratch("hosts-join-predators").join("predators");
    memas_ok(&small_predator_set(&p));
    let share = scratch("hosts-join-share");
    let start: Vec<String> = vec![
        "sh".into(),
        "-c".into(),
        "exec \"$0\" join --dir \"$1\"".into(),
        "{memas}".into(),
        share.to_str().unwrap().into(),
    ];
    let hosts = joined_hosts_file("hosts-join", "127.0.0.1", &start);
    let ckpt = format!("predator.checkpoints={}", p.display());
    let (h, r, launched) = over_hosts_and_in_one(
        "hosts-join",
        &hosts,
        &[
            "--missions",
            "200",
            "--seed",
            "6",
            "--set",
            "predator.policy=frozen",
            "--set",
            &ckpt,
        ],
        &[&share],
    );
    assert!(h["steps"].as_u64().unwrap() >= 1000, "{}", h["steps"]);
    assert_eq!(h["digest"], r["digest"]);
    let procs = processes(&launched);
    let list = procs["processes"].as_array().unwrap();
    let join = list.iter().find(|p| p["role"] == "join").unwrap();
    assert_eq!(join["host"], "b");
    for k in 0..3 {
        let pred = list
            .iter()
            .find(|p| p["name"] == format!("predator-{k}").as_str())
            .unwrap();
        assert_eq!(
            (&pred["host"], &pred["remote"]),
            (&"b".into(), &true.into())
        );
        // its networks came with the ticket, and its log stayed on its host
        assert!(share
            .join(format!("files/predator.checkpoints/predator-{k}.ckpt"))
            .exists());
        assert!(share.join(format!("logs/predator-{k}.log")).exists());
        assert!(!launched.join(format!("logs/predator-{k}.log")).exists());
    }
    let toml = std::fs::read_to_string(share.join("config/scenario.toml")).unwrap();
    assert!(
        !toml.contains(p.to_str().unwrap()),
        "the share reads its own copies"
    );
}

#[test]
fn a_predator_killed_on_a_joined_host_stops_the_run_naming_it_and_leaves_nothing() {
    let share = scratch("hosts-join-kill-share");
    let start = join_in(&share);
    let hosts = joined_hosts_file("hosts-join-kill", "127.0.0.1", &start);
    let d = scratch("hosts-join-kill");
    let (mut job, procs) = endless_over(&hosts, &d, &[]);
    let list = procs["processes"].as_array().unwrap().clone();
    assert_eq!(
        list.len(),
        10,
        "world, six agents, two bridges, a join: {procs}"
    );
    wait_for_mission(&d, 3);
    // memas ps shows the joined host's processes, running, with their host
    let ps = memas_ok(&["ps", d.to_str().unwrap(), "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&ps.stdout).unwrap();
    for r in rows.as_array().unwrap() {
        assert_eq!(r["state"], "running", "{r}");
    }
    let victim = list.iter().find(|p| p["name"] == "predator-1").unwrap();
    kill_and_see_the_run_stop(&mut job, &procs, victim["pid"].as_u64().unwrap());
}

#[test]
#[ignore = "needs root"]
fn a_host_in_a_network_namespace_of_its_own_over_a_veth_pair_gives_the_same_digest() {
    // root only (CAP_NET_ADMIN and CAP_SYS_ADMIN): host b in a network namespace of its own,
    // reached only over a veth pair, and with /dev/shm and iceoryx2's folder of its own — no
    // loopback, no shared memory, nothing between the hosts but zenoh's TCP over the veth
    let veth = veth_or_fail();
    let share = scratch("hosts-veth-share");
    let hosts = joined_hosts_file("hosts-veth", &veth.ip_here(), &start_in(&veth, &share));
    let (h, r, _) = over_hosts_and_in_one(
        "hosts-veth",
        &hosts,
        &["--missions", "400", "--seed", "7"],
        &[&share],
    );
    assert!(h["steps"].as_u64().unwrap() >= 2000, "{}", h["steps"]);
    assert_eq!(h["digest"], r["digest"]);
    let b = std::fs::read_to_string(share.join("logs/bridge-b.log")).unwrap();
    assert!(b.contains("stopped:"), "{b}");
    drop(veth);
}

#[test]
fn a_host_whose_start_command_fails_is_named_and_nothing_is_left() {
    // as ssh to a machine that cannot be reached: it says why on its standard error and ends
    let start: Vec<String> = vec![
        "sh".into(),
        "-c".into(),
        "echo 'ssh: connect to host b.example port 22: No route to host' >&2; exit 255".into(),
    ];
    let hosts = joined_hosts_file("hosts-join-fails", "127.0.0.1", &start);
    let d = scratch("hosts-join-fails");
    let mut job = launch_over(&hosts, "10", &d, &[]);
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("host b: ") && err.contains("No route to host"),
        "{err}"
    );
    // the world and host a's bridge, started before, were stopped, and cleaned after
    let run = err
        .split(", run ")
        .nth(1)
        .and_then(|r| r.split([';', ' ']).next())
        .unwrap_or_else(|| panic!("no run id in {err}"));
    assert_eq!(shm_entries(&format!("iox2_{run}_")), Vec::<String>::new());
    let left = std::process::Command::new("pgrep")
        .args(["-f", &format!("--run-id {run}")])
        .output()
        .unwrap();
    assert!(left.stdout.is_empty(), "left running: {:?}", left);
    // and a start command that does not exist is named with its host
    let hosts = joined_hosts_file(
        "hosts-join-none",
        "127.0.0.1",
        &["/nonexistent/memas".into(), "join".into()],
    );
    let e = memas(&[
        "launch",
        "--hosts",
        hosts.to_str().unwrap(),
        "--missions",
        "10",
        "--out",
        scratch("hosts-join-none").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        err.contains("host b: start") && err.contains("/nonexistent/memas"),
        "{err}"
    );
}

#[test]
#[ignore = "needs root"]
fn a_network_cut_between_hosts_stops_the_run_within_the_heartbeats_lease_naming_the_lost_link() {
    // the veth to host b goes down mid-run: no process dies and no connection is closed, the
    // packets just stop — only the heartbeats can tell. The world's deadline is set far beyond
    // the test's wait, so what stops the run is the bridges' heartbeats.
    let veth = veth_or_fail();
    let share = scratch("hosts-cut-share");
    let hosts = joined_hosts_file("hosts-cut", &veth.ip_here(), &start_in(&veth, &share));
    let d = scratch("hosts-cut");
    let (mut job, procs) = endless_over(&hosts, &d, &["--set", "runtime.deadline_s=600"]);
    wait_for_mission(&d, 3);
    assert!(ip(None, &format!("link set {} down", veth.here)));
    let t0 = std::time::Instant::now();
    let (status, err) = wait_exit(&mut job.child, 90);
    assert_eq!(status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("lost a link between hosts") && last.contains("no heartbeat"),
        "{err}"
    );
    assert!(t0.elapsed().as_secs() < 60, "took {:?}", t0.elapsed());
    nothing_left(&procs);
    drop(veth);
}

#[test]
fn ctrl_c_on_the_launcher_stops_the_processes_of_a_host_it_does_not_signal() {
    // the launcher starts a host's join in a process group of its own, as if on another
    // machine: Ctrl-C reaches the launcher's job only, and host b's share stops because its
    // join's standard input ends
    let share = scratch("hosts-ctrl-c-share");
    let start = join_in(&share);
    let hosts = joined_hosts_file("hosts-ctrl-c", "127.0.0.1", &start);
    let d = scratch("hosts-ctrl-c");
    let (mut job, procs) = endless_over(&hosts, &d, &[]);
    wait_for_mission(&d, 3);
    job.signal("-INT");
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_eq!(status.code(), Some(130), "{err}");
    nothing_left(&procs);
    // host b's processes ended at its join's word, not by the signal
    let after = processes(&d);
    for p in after["processes"].as_array().unwrap() {
        if p["name"] == "bridge-b" {
            assert_eq!(p["exit"], "exit code 0", "{p}");
        }
    }
}

#[test]
fn a_run_over_hosts_stopped_by_ctrl_c_resumes_over_them_to_the_digest_of_a_run_never_stopped() {
    // host b joined, so the predators' checkpoints are in its share's folder: the resumed run
    // goes on from the newest checkpoint of host a's processes, which host b's join finds in
    // its own folder too
    let share = scratch("hosts-resume-share");
    let start = join_in(&share);
    let hosts = joined_hosts_file("hosts-resume", "127.0.0.1", &start);
    let d = scratch("hosts-resume");
    let run = ["--seed", "12", "--set", "runtime.checkpoint_every=50"];
    let mut job = launch_over(&hosts, "600", &d, &run);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    wait_for_mission(&d, 150);
    job.signal("-INT");
    let (st, err) = wait_exit(&mut job.child, 60);
    assert_eq!(st.code(), Some(130), "{err}");
    assert_eq!(summary(&d)["complete"], false);
    // --hosts again is refused: the run keeps its hosts
    let again = memas(&[
        "launch",
        "--resume",
        d.to_str().unwrap(),
        "--hosts",
        hosts.to_str().unwrap(),
    ]);
    assert_eq!(again.status.code(), Some(2));
    let resumed = memas_ok(&["launch", "--resume", d.to_str().unwrap()]);
    let said = String::from_utf8_lossy(&resumed.stderr);
    assert!(said.contains("resumed at mission"), "{said}");
    let after = processes(&d);
    let join = after["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["role"] == "join")
        .cloned();
    assert!(
        join.is_some(),
        "the resumed run is over the same hosts: {after}"
    );
    let mut alone = vec!["--missions", "600"];
    alone.extend(run);
    let r = run_summary("hosts-resume-alone", &alone);
    let s = summary(&d);
    assert_eq!(s["complete"], true);
    assert_eq!(s["digest"], r["digest"]);
    assert_eq!(s["success_rate_by_block"], r["success_rate_by_block"]);
}

#[test]
#[ignore = "needs root"]
fn a_flood_and_a_replay_flood_from_a_network_namespace_are_bounded_and_hide_no_lost_host() {
    // a stranger in host b's network namespace connects to host a's bridge over the veth, as
    // a zenoh client of it, in the run's namespace: first a flood of 256 KiB frames at full
    // speed on every service it hears, then tokens for every domain and every heartbeat it
    // hears replayed at full speed while host b's bridge is frozen (issue 29, item 6)
    let veth = veth_or_fail();
    let share = scratch("hosts-ns-flood-share");
    let hosts = joined_hosts_file("hosts-ns-flood", &veth.ip_here(), &start_in(&veth, &share));
    let d = scratch("hosts-ns-flood");
    let (mut job, procs) = endless_over(&hosts, &d, &["--set", "runtime.deadline_s=600"]);
    wait_for_mission(&d, 2);
    let run_id = procs["run_id"].as_str().unwrap().to_string();
    let pid_of = |name: &str| pid_of(&procs, name);
    let bridge_a = pid_of("bridge-a");
    // the port chosen at launch, on bridge a's command line
    let cmdline = std::fs::read(format!("/proc/{bridge_a}/cmdline")).unwrap();
    let args: Vec<String> = cmdline
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    let endpoint = args
        .iter()
        .skip_while(|a| *a != "--listen")
        .nth(1)
        .unwrap_or_else(|| panic!("no --listen in {args:?}"))
        .clone();
    let log_a = d.join("logs/bridge-a.log");
    let rss = |pid: u64| rss_kib(pid).unwrap_or(0);
    let log_len = || std::fs::metadata(&log_a).map_or(0, |m| m.len());
    let stranger = |args: &[&str]| {
        let mut c = std::process::Command::new("ip");
        c.args(["netns", "exec", &veth.ns])
            .arg(memas_tests::bin("memas-zenoh-spray"))
            .args(["--router", &endpoint, "--run-id", &run_id])
            .arg("--zenoh-config")
            .arg(zenoh_json5())
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        c.spawn().unwrap()
    };
    // the flood: bounded in memory and in log, the run goes on
    let (rss0, log0) = (rss(bridge_a), log_len());
    let mut flood = stranger(&["--frames", "2000", "--long", "262144", "--pace-us", "0"]);
    let mut peak = rss0;
    while flood.try_wait().unwrap().is_none() {
        peak = peak.max(rss(bridge_a));
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = flood.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the stranger: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let grew = log_len() - log0;
    eprintln!(
        "flood of {} frames of 256 KiB: bridge a's RSS {rss0} → peak {peak} KiB, its log +{grew} \
         bytes",
        String::from_utf8_lossy(&out.stdout).trim()
    );
    assert!(
        peak < rss0 + 32 * 1024,
        "bridge a's RSS {rss0} → {peak} KiB"
    );
    assert!(grew < 64 * 1024, "bridge a's log grew {grew} bytes");
    assert!(
        job.child.try_wait().unwrap().is_none(),
        "the run ended under the flood"
    );
    // the replay flood and the tokens: host b's bridge frozen is still a lost host
    let mut hide = stranger(&["--hide", "60"]);
    std::thread::sleep(std::time::Duration::from_secs(3));
    memas_tests::signal(&pid_of("bridge-b").to_string(), "-STOP");
    let t0 = std::time::Instant::now();
    // when host a's bridge gives up on host b, then when the whole run has stopped
    while rss_kib(bridge_a).is_some() && t0.elapsed().as_secs() < 50 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let seen = t0.elapsed();
    let (status, err) = wait_exit(&mut job.child, 50);
    let took = t0.elapsed();
    let _ = hide.kill();
    let replayed = String::from_utf8_lossy(&hide.wait_with_output().unwrap().stdout)
        .lines()
        .last()
        .and_then(|l| l.trim().parse::<u64>().ok())
        .unwrap_or(0);
    eprintln!(
        "host a's bridge ended {:.1} s after the freeze, the run {:.1} s after it; the \
         stranger replayed {replayed} heartbeats",
        seen.as_secs_f64(),
        took.as_secs_f64()
    );
    assert!(replayed > 0, "the stranger heard no heartbeat");
    assert_eq!(status.code(), Some(3), "{err}");
    // the lease (10 s) and a margin for a loaded machine; the run waited for ever before
    assert!(seen.as_secs() < 30, "host a's bridge took {seen:?}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains("lost a link between hosts") && last.contains("no heartbeat"),
        "{err}"
    );
    nothing_left(&procs);
    drop(veth);
}
