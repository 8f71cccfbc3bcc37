//! What the tests of runs over hosts share (tests/multihost.rs, tests/joined.rs): hosts files,
//! launches over them held as jobs, the checks of what a run left, and a network namespace
//! joined by a veth pair for the tests that can run as root.

use std::path::{Path, PathBuf};

use crate::{alive, memas_ok, scratch, shm_entries, spawn_job, summary, wait_exit, wait_for_file};

/// The shipped example: the world and the navigators in host "a", the predators in host "b".
pub fn two_local() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch/hosts/two-local.toml")
}

pub fn processes(d: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(d.join("processes.json")).unwrap()).unwrap()
}

/// `memas launch --hosts HOSTS --missions M --out D EXTRA…` as a Job: killed with its whole
/// group if the test fails half-way.
pub fn launch_over(hosts: &Path, missions: &str, d: &Path, extra: &[&str]) -> crate::Job {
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
pub fn endless_over(hosts: &Path, d: &Path, extra: &[&str]) -> (crate::Job, serde_json::Value) {
    let job = launch_over(hosts, "1000000", d, extra);
    assert!(wait_for_file(&d.join("processes.json"), 60));
    (job, processes(d))
}

/// Each bridge of the launch in `d` relayed frames and refused none (a frame from another
/// run, or not made with the run key, would be refused and counted); the log of a bridge of a
/// joined host is in that host's share folder, one of `joined`.
pub fn bridges_relayed_and_refused_none(d: &Path, joined: &[&Path]) {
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
pub fn over_hosts_and_in_one(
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

/// The shipped zenoh configuration.
pub fn zenoh_json5() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../broker-config/zenoh.json5")
}

/// A hosts file of the default split (the world and the navigators in host "a", listening on
/// `ip`; the predators in host "b", which its own `start` command starts with `memas join`).
pub fn joined_hosts_file(name: &str, ip: &str, start: &[String]) -> PathBuf {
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

/// kill -9 predator 1 (pid `pid`, on host b) of the launch `job` whose `processes.json` is
/// `procs`: the launch ends with exit 3 naming it and its host, no process of the run is left
/// on either host, and neither is its shared memory or its second domain's folder.
pub fn kill_and_see_the_run_stop(job: &mut crate::Job, procs: &serde_json::Value, pid: u64) {
    crate::signal(&pid.to_string(), "-KILL");
    let (status, err) = wait_exit(&mut job.child, 60);
    assert_eq!(status.code(), Some(3), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(
        last.contains(&format!("predator 1 (pid {pid}) on host b died: signal 9")),
        "{err}"
    );
    nothing_left(procs);
    let prefix = procs["prefix"].as_str().unwrap();
    assert!(!Path::new("/tmp/iceoryx2")
        .join(format!("{prefix}d1"))
        .exists());
}

/// No process of the launch whose `processes.json` is `procs` is left running, on any host,
/// and no shared memory of its run is left.
pub fn nothing_left(procs: &serde_json::Value) {
    for p in procs["processes"].as_array().unwrap() {
        assert!(!alive(p["pid"].as_u64().unwrap()), "{} survived", p["name"]);
    }
    assert_eq!(
        shm_entries(procs["prefix"].as_str().unwrap()),
        Vec::<String>::new()
    );
}

/// The start command of a host whose `memas join` runs on this machine in the folder `share`.
pub fn join_in(share: &Path) -> Vec<String> {
    vec![
        "{memas}".into(),
        "join".into(),
        "--dir".into(),
        share.to_str().unwrap().into(),
    ]
}

/// `ip ARGS` (or `ip netns exec NS ip ARGS`), and whether it succeeded.
pub fn ip(ns: Option<&str>, args: &str) -> bool {
    let mut c = std::process::Command::new("ip");
    if let Some(ns) = ns {
        c.args(["netns", "exec", ns, "ip"]);
    }
    c.args(args.split_whitespace())
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// A network namespace joined to this one by a veth pair (`10.K.N.1` here, `.2` there),
/// removed when dropped.
pub struct Veth {
    pub ns: String,
    pub here: String,
    /// The first three bytes of its /24.
    subnet: String,
}

impl Veth {
    /// One of its own for each call (tests run at once in one process): its namespace and
    /// interfaces named after the process and a count, and a /24 of its own.
    pub fn new() -> Option<Veth> {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let k = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let pid = std::process::id();
        let v = Veth {
            ns: format!("memas-{pid}-{k}"),
            here: format!("mva{}x{k}", pid % 100_000),
            subnet: format!("10.{}.{}", 200 + k % 50, pid % 250),
        };
        let there = format!("mvb{}x{k}", pid % 100_000);
        // left by an earlier process of the same pid, killed before it cleaned up
        ip(None, &format!("link del {}", v.here));
        ip(None, &format!("netns del {}", v.ns));
        let net = &v.subnet;
        let ok = ip(None, &format!("netns add {}", v.ns))
            && ip(
                None,
                &format!("link add {} type veth peer name {there}", v.here),
            )
            && ip(None, &format!("link set {there} netns {}", v.ns))
            && ip(None, &format!("addr add {net}.1/24 dev {}", v.here))
            && ip(None, &format!("link set {} up", v.here))
            && ip(Some(&v.ns), &format!("addr add {net}.2/24 dev {there}"))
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

    /// This side's address.
    pub fn ip_here(&self) -> String {
        format!("{}.1", self.subnet)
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
pub fn start_in(veth: &Veth, share: &Path) -> Vec<String> {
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
pub fn veth_or_fail() -> Veth {
    Veth::new().expect(
        "a network namespace, a veth pair and a /dev/shm of its own need root (CAP_NET_ADMIN, \
         CAP_SYS_ADMIN) and iproute2's `ip`: this test is #[ignore = \"needs root\"], run it \
         as root with --ignored",
    )
}

/// A process's resident memory, KiB.
pub fn rss_kib(pid: u64) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let l = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    l.split_whitespace().nth(1)?.parse().ok()
}
