//! Helpers for the whole-system tests: locate (and if needed build) the workspace binaries,
//! make scratch folders, read JSON outputs.

pub mod hosts;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Once;

/// The target profile folder the test binary itself was built into (`target/debug`, …).
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test-binary>
    exe.parent()
        .and_then(Path::parent)
        .expect("target/<profile>")
        .to_path_buf()
}

/// Path of the workspace binary `name`, built with the same profile as the tests when
/// missing or stale (cargo decides). Building happens once per test process, and visibly: a
/// line and cargo's own progress on the terminal's standard error (not the test harness's
/// captured output), since on a fresh clone it takes minutes.
pub fn bin(name: &str) -> PathBuf {
    static BUILD: Once = Once::new();
    let dir = profile_dir();
    BUILD.call_once(|| {
        let profile = dir.file_name().and_then(|s| s.to_str()).unwrap_or("debug");
        // `std::io::stderr()` itself, not `eprintln!`, which the harness captures
        let _ = writeln!(
            std::io::stderr(),
            "memas-tests: building the binaries the whole-system tests start ({profile}), once"
        );
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        // and this binary's own test target: a build with a test target resolves the
        // dependencies' features as `cargo test` does (dev-dependencies included), so the
        // libraries `cargo test` built are reused, not built again with other features (four
        // minutes on a fresh clone); the other test targets are not built
        c.args([
            "build",
            "--bins",
            "--test",
            "it",
            "-p",
            "memas-bus",
            "-p",
            "memas-bridge",
            "-p",
            "memas-launch",
            "-p",
            "memas-world",
            "-p",
            "memas-agents",
            "-p",
            "memas-tests",
        ]);
        if profile == "release" {
            c.arg("--release");
        }
        if cfg!(feature = "tls") {
            // the binaries of the tests' own build, or cargo would build them without TLS
            c.args(["--features", "memas-tests/tls"]);
        }
        let st = c.status().expect("run cargo build");
        assert!(st.success(), "building the binaries failed");
    });
    dir.join(name)
}

/// Run `memas` with `args`.
pub fn memas(args: &[&str]) -> Output {
    Command::new(bin("memas"))
        .args(args)
        .output()
        .expect("run memas")
}

/// `memas ARGS` that must succeed; its standard error is the failure message.
pub fn memas_ok(args: &[&str]) -> Output {
    let out = memas(args);
    assert!(
        out.status.success(),
        "memas {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A fresh, empty scratch folder named after the test, and numbered: the tests of one binary
/// share its pid, and two of them may pick one name.
pub fn scratch(test: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let d = std::env::temp_dir().join(format!("memas-test-{test}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// Parse `dir/summary.json`.
pub fn summary(dir: &Path) -> serde_json::Value {
    let b = std::fs::read(dir.join("summary.json")).expect("summary.json exists");
    serde_json::from_slice(&b).expect("summary.json is JSON")
}

/// `memas run ARGS` into a scratch folder of its own (`name`): its summary.
pub fn run_summary(name: &str, args: &[&str]) -> serde_json::Value {
    let d = scratch(name);
    let mut a = vec!["run", "--out", d.to_str().unwrap()];
    a.extend_from_slice(args);
    memas_ok(&a);
    summary(&d)
}

/// The flags of `memas train-predators` for the small seeded set the tests use (in-process,
/// 60 missions, 20 of them recorded) into `out`.
pub fn small_predator_set(out: &Path) -> Vec<&str> {
    vec![
        "train-predators",
        "--seed",
        "3",
        "--missions",
        "60",
        "--record-missions",
        "20",
        "--in-process",
        "--out",
        out.to_str().unwrap(),
    ]
}

/// Start `memas` with `args` in the background (stdout and stderr piped).
pub fn memas_spawn(args: &[&str]) -> std::process::Child {
    Command::new(bin("memas"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn memas")
}

/// Wait for `path` to exist (a launch writes `processes.json` once every process is spawned).
pub fn wait_for_file(path: &Path, secs: u64) -> bool {
    let t0 = std::time::Instant::now();
    while t0.elapsed() < std::time::Duration::from_secs(secs) {
        if path.exists() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    false
}

pub use memas_bus::process::pid_alive as alive;

/// `/dev/shm` entries whose name starts with `prefix`.
pub fn shm_entries(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Start `memas launch` with `args` in the background and return it with the run's
/// `processes.json` once every process is spawned. Its processes publish their status every
/// 20 ms (unless `args` say otherwise), so that [`wait_for_mission`] sees a mission soon after
/// it starts, not up to a quarter of a second (hundreds of missions) later.
pub fn launch_in_background(args: &[&str]) -> (std::process::Child, serde_json::Value) {
    let out = args
        .windows(2)
        .find(|w| w[0] == "--out")
        .map(|w| PathBuf::from(w[1]))
        .expect("an --out folder");
    let mut a = vec!["launch", "--set", "runtime.status_ms=20"];
    a.extend_from_slice(args);
    let child = memas_spawn(&a);
    assert!(
        wait_for_file(&out.join("processes.json"), 60),
        "no processes.json in {}",
        out.display()
    );
    let procs = serde_json::from_slice(&std::fs::read(out.join("processes.json")).expect("read"))
        .expect("processes.json is JSON");
    (child, procs)
}

/// The pid of process `name` of a launch's `processes.json`.
pub fn pid_of(procs: &serde_json::Value, name: &str) -> u64 {
    procs["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .and_then(|p| p["pid"].as_u64())
        .unwrap_or_else(|| panic!("no {name} in {procs}"))
}

/// Wait until the world of the launch in `dir` has reached mission `m` (its status service
/// says so; `memas ps --json`), failing after a minute, or at once if the run has ended.
pub fn wait_for_mission(dir: &Path, m: u64) {
    let t0 = std::time::Instant::now();
    loop {
        assert!(
            !dir.join("summary.json").exists(),
            "the run in {} ended before mission {m} was seen: make it longer",
            dir.display()
        );
        let ps = memas_ok(&["ps", dir.to_str().expect("utf-8 path"), "--json"]);
        let rows: serde_json::Value = serde_json::from_slice(&ps.stdout).expect("ps JSON");
        let world = rows
            .as_array()
            .and_then(|r| r.iter().find(|r| r["role"] == "world").cloned());
        if world
            .and_then(|w| w["mission"].as_u64())
            .is_some_and(|x| x >= m)
        {
            return;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(60),
            "the run in {} never reached mission {m}",
            dir.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// The `--set` flags of a run whose navigators predict with the online opponent model alone.
pub const ONLINE_ALONE: &[&str] = &[
    "--set",
    "navigator.prediction.enabled=true",
    "--set",
    "navigator.prediction.online=true",
    "--set",
    "navigator.prediction.models=[]",
];

/// Wait for a spawned `memas` to end, failing after `secs` seconds; its exit status and the
/// whole of its standard error.
pub fn wait_exit(child: &mut std::process::Child, secs: u64) -> (std::process::ExitStatus, String) {
    use std::io::Read;
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
        if t0.elapsed() >= std::time::Duration::from_secs(secs) {
            let seen = hung(child);
            panic!("the launcher did not stop within {secs} s; what it was doing:\n{seen}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        e.read_to_string(&mut err).expect("stderr");
    }
    (status, err)
}

/// What a launcher that did not stop was doing, for the failure message: its processes and
/// their states, each thread's kernel wait channel, then — killed — what it had said.
fn hung(child: &mut std::process::Child) -> String {
    use std::io::Read;
    let pid = child.id();
    let ps = |args: &[&str]| {
        Command::new("ps")
            .args(args)
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_default()
    };
    let mut seen = ps(&[
        "-o",
        "pid,stat,wchan:24,etimes,args",
        "-p",
        &pid.to_string(),
    ]);
    seen += &ps(&[
        "-o",
        "pid,stat,wchan:24,etimes,args",
        "--ppid",
        &pid.to_string(),
    ]);
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let read = |f: &str| std::fs::read_to_string(t.path().join(f)).unwrap_or_default();
        seen += &format!(
            "thread {}: {} in {}\n",
            t.file_name().to_string_lossy(),
            read("comm").trim(),
            read("wchan")
        );
    }
    let _ = child.kill();
    let _ = child.wait();
    // a child of the launcher may still hold the pipe: read what came for a few seconds only
    if let Some(mut e) = child.stderr.take() {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut err = String::new();
            let _ = e.read_to_string(&mut err);
            let _ = tx.send(err);
        });
        seen += &rx
            .recv_timeout(std::time::Duration::from_secs(5))
            .unwrap_or_else(|_| "(its standard error stayed open)".into());
    }
    seen
}

/// A `memas` started as a shell starts a job, in a process group of its own: a signal to the
/// group ([`Job::signal`]) reaches the launcher and every process it starts, as Ctrl-C or
/// Ctrl-Z in a terminal does, and not this test. A job still running when dropped (its test
/// failed) is killed with its whole group, so a failing test leaves nothing running.
pub struct Job {
    pub child: std::process::Child,
}

impl Job {
    /// `kill -SIG -- -PGID` ("-INT", "-STOP", …).
    pub fn signal(&self, sig: &str) {
        signal(&format!("-{}", self.child.id()), sig);
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = Command::new("kill")
                .args(["-KILL", "--", &format!("-{}", self.child.id())])
                .status();
            let _ = self.child.wait();
        }
    }
}

/// Start `memas ARGS` as a [`Job`].
pub fn spawn_job(args: &[&str]) -> Job {
    use std::os::unix::process::CommandExt;
    let child = Command::new(bin("memas"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("spawn memas");
    Job { child }
}

/// `kill -SIG -- WHOM` (a pid, or `-pgid`).
pub fn signal(whom: &str, sig: &str) {
    let st = Command::new("kill")
        .args([sig, "--", whom])
        .status()
        .expect("run kill");
    assert!(st.success(), "kill {sig} {whom}");
}

/// A digest of every file below `dir` (names and contents): equal before and after means
/// nothing in the folder changed.
pub fn tree_digest(dir: &Path) -> String {
    use sha2::{Digest, Sha256};
    fn walk(d: &Path, base: &Path, h: &mut Sha256) {
        let mut entries: Vec<_> = std::fs::read_dir(d)
            .expect("read_dir")
            .flatten()
            .map(|e| e.path())
            .collect();
        entries.sort();
        for p in entries {
            let rel = p.strip_prefix(base).expect("below base");
            h.update(rel.to_string_lossy().as_bytes());
            if p.is_dir() {
                walk(&p, base, h);
            } else {
                h.update(std::fs::read(&p).expect("read"));
            }
        }
    }
    let mut h = Sha256::new();
    walk(dir, dir, &mut h);
    format!("{:x}", h.finalize())
}

/// The next of a xorshift64 sequence from `x` (the fault tests' sprays: cheap, seeded, the
/// same bytes every run).
pub fn xorshift(x: &mut u64) -> u64 {
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    *x
}
