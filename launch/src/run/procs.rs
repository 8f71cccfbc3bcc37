//! The processes of a run's share — on the launcher's host, or on another host under
//! `memas join` — each started the one way ([`Share`]), handed the run key, watched and
//! stopped: what `memas launch` (`spawn.rs`) and `memas join` (`join/`) have in common.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use memas_bus::auth::RunKey;
use memas_world::process::agent_label;

use crate::run::hosts::Hosts;
use crate::Failure;

/// One process of a run.
pub(crate) struct Proc {
    pub label: String,
    pub role: &'static str,
    pub id: usize,
    /// Its pid on its own host.
    pub pid: u32,
    pub run: Running,
    pub exited: Option<ExitStatus>,
    /// Its host, in a run over hosts.
    pub host: Option<String>,
}

/// How a process is watched.
pub(crate) enum Running {
    /// A child of this process.
    Here(Child),
    /// Started on another host by that host's `memas join`, which reports its exit.
    There(Arc<Reports>),
}

/// What a host's `memas join` has said of its processes (`join/launcher.rs` fills it).
#[derive(Default)]
pub(crate) struct Reports {
    /// The exit status of each process by label, with the last line of its log.
    pub exits: Mutex<HashMap<String, (ExitStatus, String)>>,
    /// The missions of each process's checkpoints on its host, said as the join stopped.
    pub checkpoints: Mutex<HashMap<String, std::collections::BTreeSet<u64>>>,
    /// The join's reports ended (it exited, or its host was lost).
    pub ended: std::sync::atomic::AtomicBool,
}

impl Proc {
    /// `navigator 2 (pid 123)`, and `on host b` in a run over hosts.
    pub fn who(&self) -> String {
        let on = self
            .host
            .as_ref()
            .map_or(String::new(), |h| format!(" on host {h}"));
        format!("{} {} (pid {}){on}", self.role, self.id, self.pid)
    }

    pub(crate) fn here(
        label: String,
        role: &'static str,
        id: usize,
        child: Child,
        host: Option<String>,
    ) -> Proc {
        Proc {
            label,
            role,
            id,
            pid: child.id(),
            run: Running::Here(child),
            exited: None,
            host,
        }
    }

    /// A child of this process (whose memory can be read here)?
    pub fn is_here(&self) -> bool {
        matches!(self.run, Running::Here(_))
    }

    /// Its exit status, if it has exited (reaping a child).
    fn poll(&mut self) -> Option<ExitStatus> {
        if self.exited.is_none() {
            self.exited = match &mut self.run {
                Running::Here(c) => c.try_wait().ok().flatten(),
                Running::There(r) => r
                    .exits
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .get(&self.label)
                    .map(|(st, _)| *st),
            };
        }
        self.exited
    }

    /// Its last words: the last line of its log (`logs`: the folder of the logs of this host's
    /// processes), or what its host's join reported.
    pub fn last_words(&self, logs: &Path) -> String {
        match &self.run {
            Running::Here(_) => last_line(&logs.join(format!("{}.log", self.label))),
            Running::There(r) => r
                .exits
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get(&self.label)
                .map(|(_, l)| l.clone())
                .unwrap_or_default(),
        }
    }
}

impl Proc {
    /// The missions of its checkpoints: in `dir` for a process of this host, as its join said
    /// for one of another.
    pub fn checkpoint_missions(&self, dir: &Path) -> std::collections::BTreeSet<u64> {
        match &self.run {
            Running::Here(_) => memas_bus::files::checkpoint_missions(dir, &self.label),
            Running::There(r) => r
                .checkpoints
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .get(&self.label)
                .cloned()
                .unwrap_or_default(),
        }
    }
}

/// The message log of process `label` in a run folder (`memas launch --record`).
pub fn log_path(dir: &Path, label: &str) -> PathBuf {
    dir.join("record").join(format!("{label}.log"))
}

/// The log `<logs>/<name>.log`, opened to append: a restart appends, so the crash stays
/// readable.
pub(crate) fn open_log(logs: &Path, name: &str) -> Result<std::fs::File, Failure> {
    let p = logs.join(format!("{name}.log"));
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&p)
        .map_err(|e| Failure::Io(format!("{}: {e}", p.display())))
}

/// How the processes of one host's share of a run start: the binaries, the files every
/// process reads (scenario, iceoryx2 config) and the folders they write in.
pub(crate) struct Share<'a> {
    pub bins: PathBuf,
    pub scenario: PathBuf,
    pub run_id: &'a str,
    pub iox_config: PathBuf,
    pub logs: PathBuf,
    /// `--record`: the run folder whose `record/` takes each process's message log.
    pub record: Option<PathBuf>,
    /// `runtime.checkpoint_every > 0`: the folder of the checkpoints, and the cadence.
    pub checkpoints: Option<(PathBuf, u64)>,
    /// Going on from the checkpoints of this mission.
    pub resume: Option<u64>,
    pub navigators: usize,
    /// A run over hosts: the domain and host of every process (0: the world).
    pub hosts: Option<&'a Hosts>,
    /// Per agent, the external command in its place (scenario `external.*`).
    pub external: Vec<Option<Vec<String>>>,
}

impl Share<'_> {
    fn log_file(&self, name: &str) -> Result<std::fs::File, Failure> {
        open_log(&self.logs, name)
    }

    /// The command of the process at `index` (0: the world, 1 + i: agent i), its arguments
    /// but its own: our binary, or the agent's external command followed by `--role`.
    fn command(&self, role: &str, label: &str, index: usize) -> Command {
        let external = index
            .checked_sub(1)
            .and_then(|i| self.external.get(i))
            .and_then(|c| c.as_ref());
        let mut c = match external {
            Some(words) => {
                let mut c = Command::new(&words[0]);
                c.args(&words[1..]).arg("--role").arg(role);
                c
            }
            None => Command::new(self.bins.join(role)),
        };
        c.arg("--scenario")
            .arg(&self.scenario)
            .arg("--run-id")
            .arg(self.run_id)
            .arg("--iox-config")
            .arg(&self.iox_config);
        let domain = self.hosts.map_or(0, |h| h.placement[index]);
        if domain > 0 {
            c.arg("--domain").arg(domain.to_string());
        }
        if let Some(dir) = &self.record {
            c.arg("--record").arg(log_path(dir, label));
        }
        if let Some((dir, every)) = &self.checkpoints {
            c.arg("--checkpoints")
                .arg(dir)
                .arg("--checkpoint-every")
                .arg(every.to_string());
        }
        if let Some(m) = self.resume {
            c.arg("--resume").arg(m.to_string());
        }
        c
    }

    fn host_of(&self, index: usize) -> Option<String> {
        self.hosts.map(|h| h.host_of(index).to_string())
    }

    /// Start the world, which writes its result to `result`; its standard output (the
    /// progress lines) is piped.
    pub fn world(&self, result: &Path, key: &RunKey) -> Result<(Proc, ChildStdout), Failure> {
        let mut c = self.command("world", "world", 0);
        c.arg("--result").arg(result);
        c.stdout(Stdio::piped()).stderr(self.log_file("world")?);
        let mut child = spawn_with_key(&mut c, key)?;
        let out = child.stdout.take().expect("piped");
        Ok((
            Proc::here("world".into(), "world", 0, child, self.host_of(0)),
            out,
        ))
    }

    /// Start agent `i` (navigators first).
    pub fn agent(&self, i: usize, key: &RunKey) -> Result<Proc, Failure> {
        let (role, id) = if i < self.navigators {
            ("navigator", i)
        } else {
            ("predator", i - self.navigators)
        };
        let label = agent_label(self.navigators, i);
        let mut c = self.command(role, &label, 1 + i);
        c.arg("--index").arg(id.to_string());
        let f = self.log_file(&label)?;
        c.stdout(f.try_clone().map_err(|e| Failure::Io(e.to_string()))?)
            .stderr(f);
        let child = spawn_with_key(&mut c, key)?;
        Ok(Proc::here(label, role, id, child, self.host_of(1 + i)))
    }

    /// Start the bridge of domain `d` of a run over hosts, if anything crosses its border.
    pub fn bridge(&self, d: usize, key: &RunKey) -> Result<Option<Proc>, Failure> {
        let Some(h) = self.hosts else {
            return Ok(None);
        };
        let bin = self.bins.join("bridge");
        let Some(mut c) = h.bridge_command(d, &bin, self.run_id, &self.iox_config, self.navigators)
        else {
            return Ok(None);
        };
        let name = h.hosts[d].name.clone();
        let label = format!("bridge-{name}");
        let f = self.log_file(&label)?;
        c.stdout(f.try_clone().map_err(|e| Failure::Io(e.to_string()))?)
            .stderr(f);
        let child = spawn_with_key(&mut c, key)?;
        Ok(Some(Proc::here(label, "bridge", d, child, Some(name))))
    }
}

/// Spawn `c` with a piped standard input, and hand it the run key.
fn spawn_with_key(c: &mut Command, key: &RunKey) -> Result<Child, Failure> {
    let what = c.get_program().to_string_lossy().to_string();
    let mut child = c
        .stdin(Stdio::piped())
        .spawn()
        .map_err(|e| Failure::Io(format!("spawn {what}: {e}")))?;
    hand_key(&mut child, key).map_err(|e| Failure::Io(format!("{what}: {e}")))?;
    Ok(child)
}

/// Write the run key to `child`'s standard input and close it: the child reads it to the end
/// (memas_bus::auth::RunKey::read_from).
pub fn hand_key(child: &mut Child, key: &RunKey) -> std::io::Result<()> {
    use std::io::Write;
    let mut stdin = child
        .stdin
        .take()
        .ok_or_else(|| std::io::Error::other("the child's standard input is not a pipe"))?;
    stdin.write_all(format!("{}\n", key.to_hex()).as_bytes())
}

/// Record the exit status of every process that has exited (reaping the children).
pub(crate) fn reap(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        p.poll();
    }
}

/// Stop whatever still runs (SIGTERM, then SIGKILL after 3 s; a host's join: the end of its
/// standard input, then SIGKILL after 10 s) and reap everything; a process of another host is
/// stopped by its join, and waited for until the join has said so or ended.
pub(crate) fn stop_all(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        match &mut p.run {
            // a join stops when its standard input ends (over ssh too): it stops its share
            Running::Here(c) if p.exited.is_none() && c.stdin.is_some() => drop(c.stdin.take()),
            Running::Here(_) if p.exited.is_none() => memas_bus::process::terminate(p.pid),
            _ => {}
        }
    }
    let t0 = Instant::now();
    for p in procs.iter_mut() {
        // a join is given the time its share takes to stop
        let grace = Duration::from_secs(if p.role == "join" { 10 } else { 3 });
        while p.poll().is_none() {
            match &mut p.run {
                Running::Here(c) if t0.elapsed() > grace => {
                    let _ = c.kill();
                    p.exited = c.wait().ok();
                    break;
                }
                Running::There(r)
                    if r.ended.load(std::sync::atomic::Ordering::SeqCst)
                        || t0.elapsed() > Duration::from_secs(10) =>
                {
                    // its join ended without a word of it: its host has it, or lost it
                    break;
                }
                _ => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }
    // every join has ended: what it said last (its checkpoints) is read to the end
    for p in procs.iter() {
        if let Running::There(r) = &p.run {
            while !r.ended.load(std::sync::atomic::Ordering::SeqCst)
                && t0.elapsed() < Duration::from_secs(15)
            {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
    }
}

/// Did a child end on Ctrl-C: exit 130 from its own catcher, or killed by the SIGINT itself in
/// the moment after its exec, before the catcher is in (`memas_bus::process::begin`)?
pub(crate) fn ended_on_ctrl_c(st: ExitStatus) -> bool {
    use std::os::unix::process::ExitStatusExt;
    st.code() == Some(130) || st.signal() == Some(libc::SIGINT)
}

pub(crate) fn describe_status(st: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

/// The last non-empty line of the file at `p` (a process's log), or "".
pub(crate) fn last_line(p: &Path) -> String {
    std::fs::read_to_string(p)
        .ok()
        .and_then(|s| {
            s.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_default()
}

/// Remove what a run's dead processes left on this machine: in each of `domains` (a domain's
/// index and config) its dead nodes' resources and, past the first, its root folder; then
/// every file of `prefix` in /dev/shm (the run's, whose domains' prefixes start with it, or
/// one domain's). Returns the files.
pub(crate) fn clean_domains(domains: &[(usize, memas_bus::ipc::Config)], prefix: &str) -> usize {
    for (d, cfg) in domains {
        let _ = memas_bus::ipc::list_nodes(cfg, true);
        if *d > 0 {
            let _ = std::fs::remove_dir_all(memas_bus::ipc::root_path(cfg));
        }
    }
    crate::run::iceoryx_files::remove_stale(prefix)
}

/// Peaks of the proportional set sizes of this host's processes, sampled about once a second.
pub(crate) struct PssPeaks {
    pub each: Vec<u64>,
    pub total: u64,
    last: Option<Instant>,
}

impl PssPeaks {
    pub fn new(n: usize) -> PssPeaks {
        PssPeaks {
            each: vec![0; n],
            total: 0,
            last: None,
        }
    }

    pub fn sample(&mut self, procs: &[Proc]) {
        if self
            .last
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        self.last = Some(Instant::now());
        if self.each.len() < procs.len() {
            self.each.resize(procs.len(), 0);
        }
        let mut sum = 0;
        for (p, peak) in procs.iter().zip(self.each.iter_mut()) {
            if p.exited.is_none() && p.is_here() {
                let v = memas_bus::process::pss_kib(p.pid as u64).unwrap_or(0);
                *peak = (*peak).max(v);
                sum += v;
            }
        }
        self.total = self.total.max(sum);
    }
}
