//! A run over hosts (issue 15): its processes in two iceoryx2 domains of their own on this
//! machine (their own prefix and root path: no shared memory crosses), joined only by zenoh
//! over TCP on 127.0.0.1 through one bridge per domain. Every verdict is a digest against the
//! run in one process, or what is left after a kill; waits only bound how long a failure takes
//! to show.

use std::path::{Path, PathBuf};

use memas_tests::{
    alive, memas, memas_ok, memas_spawn, run_summary, scratch, shm_entries, small_predator_set,
    spawn_job, summary, wait_exit, wait_for_file, wait_for_mission,
};

/// The shipped example: the world and the navigators in host "a", the predators in host "b".
fn two_local() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch/hosts/two-local.toml")
}

fn processes(d: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(d.join("processes.json")).unwrap()).unwrap()
}

/// `memas launch --hosts HOSTS --missions M --out D EXTRA…` as a Job: killed with its whole
/// group if the test fails half-way.
fn launch_over(hosts: &Path, missions: &str, d: &Path, extra: &[&str]) -> memas_tests::Job {
    let mut args = vec![
        "launch",
        "--hosts",
        hosts.to_str().unwrap(),
        "--missions",
        missions,
        "--out",
        d.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    spawn_job(&args)
}

/// A launch over `hosts` with no end in sight (`extra` flags added) into `d`, and its
/// `processes.json` once every process is spawned.
fn endless_over(hosts: &Path, d: &Path, extra: &[&str]) -> (memas_tests::Job, serde_json::Value) {
    let job = launch_over(hosts, "1000000", d, extra);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    (job, processes(d))
}

/// Each bridge of the launch in `d` relayed frames and refused none (a frame from another
/// run, or not made with the run key, would be refused and counted); the log of a bridge of a
/// joined host is in that host's share folder, one of `joined`.
fn bridges_relayed_and_refused_none(d: &Path, joined: &[&Path]) {
    let procs = processes(d);
    let bridges: Vec<_> = procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["role"] == "bridge")
        .cloned()
        .collect();
    assert_eq!(bridges.len(), 2, "{procs}");
    for br in bridges {
        let name = format!("{}.log", br["name"].as_str().unwrap());
        let log = std::iter::once(d)
            .chain(joined.iter().copied())
            .find_map(|f| std::fs::read_to_string(f.join("logs").join(&name)).ok())
            .unwrap_or_else(|| panic!("no {name} in {} nor {joined:?}", d.display()));
        let said = log.lines().find(|l| l.contains("stopped:")).unwrap_or("");
        let out: u64 = said
            .split("stopped: ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0);
        assert!(out > 0 && said.contains(" 0 refused"), "{log}");
    }
}

/// `memas launch --hosts HOSTS …` and `memas run …` of the same flags: both summaries, after
/// checking that every process of the launch (bridges too) ended cleanly, that each bridge
/// relayed frames and refused none, and that the run left no shared memory nor domain folder.
fn over_hosts_and_in_one(
    name: &str,
    hosts: &Path,
    extra: &[&str],
    joined: &[&Path],
) -> (serde_json::Value, serde_json::Value, PathBuf) {
    let a = scratch(&format!("{name}-hosts"));
    let b = scratch(&format!("{name}-run"));
    let mut la = vec![
        "launch",
        "--hosts",
        hosts.to_str().unwrap(),
        "--out",
        a.to_str().unwrap(),
    ];
    la.extend(extra);
    memas_ok(&la);
    let mut lb = vec!["run", "--out", b.to_str().unwrap()];
    lb.extend(extra);
    memas_ok(&lb);
    let procs = processes(&a);
    let list = procs["processes"].as_array().unwrap();
    for p in list {
        assert_eq!(p["exit"], "exit code 0", "{p}");
        assert!(p["host"].is_string(), "{p}");
    }
    bridges_relayed_and_refused_none(&a, joined);
    let prefix = procs["prefix"].as_str().unwrap();
    assert_eq!(shm_entries(prefix), Vec::<String>::new());
    let domain_root = Path::new("/tmp/iceoryx2").join(format!("{prefix}d1"));
    assert!(!domain_root.exists(), "{} left", domain_root.display());
    (summary(&a), summary(&b), a)
}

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

/// The shipped zenoh configuration.
fn zenoh_json5() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../broker-config/zenoh.json5")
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
    for p in &list {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(
        shm_entries(procs["prefix"].as_str().unwrap()),
        Vec::<String>::new()
    );
}

/// A hosts file of the default split (the world and the navigators in host "a", listening on
/// `ip`; the predators in host "b", which its own `start` command starts with `memas join`).
fn joined_hosts_file(name: &str, ip: &str, start: &[String]) -> PathBuf {
    let zenoh = Path::new(env!("CARGO_MANIFEST_DIR")).join("../broker-config/zenoh.json5");
    let path = scratch(&format!("{name}-file")).join("joined.toml");
    std::fs::write(
        &path,
        format!(
            "[zenoh]\nconfig = {:?}\n\n[[host]]\nname = \"a\"\nruns = [\"world\", \"navigators\"]\n\
             listen = [\"tcp/{ip}:0\"]\n\n[[host]]\nname = \"b\"\nruns = [\"predators\"]\n\
             connect = [\"a\"]\nstart = {start:?}\n",
            zenoh.display()
        ),
    )
    .unwrap();
    path
}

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
    let start: Vec<String> = vec![
        "{memas}".into(),
        "join".into(),
        "--dir".into(),
        share.to_str().unwrap().into(),
    ];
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

/// kill -9 predator 1 (pid `pid`, on host b) of the launch `job` whose `processes.json` is
/// `procs`: the launch ends with exit 3 naming it and its host, no process of the run is left
/// on either host, and neither is its shared memory or its second domain's folder.
fn kill_and_see_the_run_stop(job: &mut memas_tests::Job, procs: &serde_json::Value, pid: u64) {
    memas_tests::signal(&pid.to_string(), "-KILL");
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_eq!(status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains(&format!("predator 1 (pid {pid}) on host b died: signal 9")),
        "{err}"
    );
    for p in procs["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    let prefix = procs["prefix"].as_str().unwrap();
    assert_eq!(shm_entries(prefix), Vec::<String>::new());
    assert!(!Path::new("/tmp/iceoryx2")
        .join(format!("{prefix}d1"))
        .exists());
}

/// `ip ARGS` (or `ip netns exec NS ip ARGS`), and whether it succeeded.
fn ip(ns: Option<&str>, args: &str) -> bool {
    let mut c = std::process::Command::new("ip");
    if let Some(ns) = ns {
        c.args(["netns", "exec", ns, "ip"]);
    }
    c.args(args.split_whitespace())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A network namespace joined to this one by a veth pair (`10.213.N.1` here, `.2` there),
/// removed when dropped.
struct Veth {
    ns: String,
    here: String,
}

impl Veth {
    fn new() -> Option<Veth> {
        let n = std::process::id() % 250;
        let v = Veth {
            ns: format!("memas-{}", std::process::id()),
            here: format!("mva{}", std::process::id() % 100_000),
        };
        let there = format!("mvb{}", std::process::id() % 100_000);
        let ok = ip(None, &format!("netns add {}", v.ns))
            && ip(
                None,
                &format!("link add {} type veth peer name {there}", v.here),
            )
            && ip(None, &format!("link set {there} netns {}", v.ns))
            && ip(None, &format!("addr add 10.213.{n}.1/24 dev {}", v.here))
            && ip(None, &format!("link set {} up", v.here))
            && ip(
                Some(&v.ns),
                &format!("addr add 10.213.{n}.2/24 dev {there}"),
            )
            && ip(Some(&v.ns), &format!("link set {there} up"))
            && ip(Some(&v.ns), "link set lo up")
            // and a /dev/shm of its own can be mounted there (CAP_SYS_ADMIN)
            && std::process::Command::new("ip")
                .args(["netns", "exec", &v.ns, "mount", "-t", "tmpfs", "tmpfs", "/dev/shm"])
                .stderr(std::process::Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
        ok.then_some(v)
    }

    fn ip_here(&self) -> String {
        format!("10.213.{}.1", std::process::id() % 250)
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        ip(None, &format!("link del {}", self.here));
        ip(None, &format!("netns del {}", self.ns));
    }
}

/// The start command of host b in `veth`'s network namespace, with a /dev/shm and an
/// iceoryx2 folder of its own (a mount namespace of its own: `ip netns exec` makes one).
fn start_in(veth: &Veth, share: &Path) -> Vec<String> {
    vec![
        "ip".into(),
        "netns".into(),
        "exec".into(),
        veth.ns.clone(),
        "sh".into(),
        "-c".into(),
        "mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && \
         mount -t tmpfs tmpfs /tmp/iceoryx2 && exec \"$0\" join --dir \"$1\""
            .into(),
        "{memas}".into(),
        share.to_str().unwrap().into(),
    ]
}

/// A veth pair to a network namespace of its own, or `None` (and why, said) without root.
fn veth_or_skip() -> Option<Veth> {
    let v = Veth::new();
    if v.is_none() {
        eprintln!(
            "skipped: a network namespace, a veth pair and a /dev/shm of its own need root \
             (CAP_NET_ADMIN, CAP_SYS_ADMIN) and iproute2's `ip`"
        );
    }
    v
}

#[test]
fn a_host_in_a_network_namespace_of_its_own_over_a_veth_pair_gives_the_same_digest() {
    // root only (CAP_NET_ADMIN and CAP_SYS_ADMIN): host b in a network namespace of its own,
    // reached only over a veth pair, and with /dev/shm and iceoryx2's folder of its own — no
    // loopback, no shared memory, nothing between the hosts but zenoh's TCP over the veth
    let Some(veth) = veth_or_skip() else { return };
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
fn a_network_cut_between_hosts_stops_the_run_within_zenohs_lease_naming_the_lost_link() {
    // the veth to host b goes down mid-run: no process dies and no connection is closed, the
    // packets just stop — only zenoh's lease can tell. The world's deadline is set far beyond
    // the test's wait, so what stops the run is the liveliness of the bridges.
    let Some(veth) = veth_or_skip() else { return };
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
        last.contains("lost a link between hosts") && last.contains("left zenoh"),
        "{err}"
    );
    assert!(t0.elapsed().as_secs() < 60, "took {:?}", t0.elapsed());
    for p in procs["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(
        shm_entries(procs["prefix"].as_str().unwrap()),
        Vec::<String>::new()
    );
    drop(veth);
}

#[test]
fn ctrl_c_on_the_launcher_stops_the_processes_of_a_host_it_does_not_signal() {
    // host b's join in a session of its own (setsid), as on another machine: Ctrl-C reaches the
    // launcher's job only, and host b's share stops because its join's standard input ends
    let share = scratch("hosts-ctrl-c-share");
    let start: Vec<String> = vec![
        "setsid".into(),
        "{memas}".into(),
        "join".into(),
        "--dir".into(),
        share.to_str().unwrap().into(),
    ];
    let hosts = joined_hosts_file("hosts-ctrl-c", "127.0.0.1", &start);
    let d = scratch("hosts-ctrl-c");
    let (mut job, procs) = endless_over(&hosts, &d, &[]);
    wait_for_mission(&d, 3);
    job.signal("-INT");
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_eq!(status.code(), Some(130), "{err}");
    for p in procs["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(
        shm_entries(procs["prefix"].as_str().unwrap()),
        Vec::<String>::new()
    );
    // host b's processes ended at its join's word, not by the signal
    let after = processes(&d);
    for p in after["processes"].as_array().unwrap() {
        if p["name"] == "bridge-b" {
            assert_eq!(p["exit"], "exit code 0", "{p}");
        }
    }
}
