//! What every process binary (`world`, `navigator`, `predator`) shares: its arguments, dying
//! with the launcher, and running a node over iceoryx2.

use std::path::PathBuf;

use crate::auth::RunKey;
use crate::ipc::{IpcTransport, Membership};
use crate::transport::{BusError, LoopTiming, Node, RunEnd, Transport};

/// Arguments of a process binary; `memas launch` passes them.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// The resolved scenario file of the run.
    #[arg(long)]
    pub scenario: PathBuf,
    /// The run id (hex): header field and iceoryx2 prefix `iox2_<run>_`.
    #[arg(long)]
    pub run_id: String,
    /// The iceoryx2 config template (broker-config/iceoryx2.toml or the run's copy).
    #[arg(long)]
    pub iox_config: PathBuf,
    /// Write every frame this process publishes to this message log (`memas launch --record`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Folder of the run's checkpoints.
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    /// Checkpoint every this many missions (0: never).
    #[arg(long, default_value_t = 0)]
    pub checkpoint_every: u64,
    /// Go on from this process's checkpoint of this mission (a restart).
    #[arg(long)]
    pub resume: Option<u64>,
    /// The iceoryx2 domain this process runs in, in a run over hosts (the crate memas-bridge; 0: the
    /// run's own, the only one of a run on one host).
    #[arg(long, default_value_t = 0)]
    pub domain: usize,
}

impl ProcessArgs {
    /// `node` set up to checkpoint (`with`) when the run has a checkpoint folder, and restored
    /// (`restore`) from this process's checkpoint when it resumes. The one place the process
    /// binaries read `--checkpoints`, `--checkpoint-every` and `--resume`.
    pub fn checkpointed<N>(
        &self,
        node: N,
        label: &str,
        with: impl FnOnce(N, PathBuf, u64) -> N,
        restore: impl FnOnce(N, &[u8]) -> Result<N, String>,
    ) -> Result<N, String> {
        let node = match &self.checkpoints {
            Some(dir) => with(node, dir.clone(), self.checkpoint_every),
            None => node,
        };
        match self.resume_bytes(label)? {
            Some(b) => restore(node, &b)
                .map_err(|e| format!("checkpoint of mission {}: {e}", self.resume.unwrap_or(0))),
            None => Ok(node),
        }
    }

    /// The bytes of this process's checkpoint to resume from, if it resumes.
    fn resume_bytes(&self, label: &str) -> Result<Option<Vec<u8>>, String> {
        let (Some(m), Some(dir)) = (self.resume, self.checkpoints.as_ref()) else {
            return Ok(None);
        };
        let p = crate::files::checkpoint_path(dir, label, m);
        std::fs::read(&p)
            .map(Some)
            .map_err(|e| format!("{}: {e}", p.display()))
    }

    pub fn run_id_u64(&self) -> Result<u64, BusError> {
        parse_run_id(&self.run_id)
    }
}

/// The first lines of every process of a run (the bridge's too): catch Ctrl-C, die with the
/// launcher, log to stderr, and read the run key from standard input (crate::auth).
pub fn begin() -> Result<RunKey, String> {
    catch_termination();
    die_with_parent();
    raise_open_files_limit();
    RunKey::read_from(std::io::stdin().lock())
}

/// The common start of every process binary: [`begin`], then read the process's view of the
/// scenario with `load` and parse the run id.
pub fn start<T>(
    args: &ProcessArgs,
    load: impl Fn(&std::path::Path) -> Result<T, String>,
) -> Result<(T, u64, RunKey), String> {
    let key = begin()?;
    let sc = load(&args.scenario)?;
    let run_id = args.run_id_u64().map_err(|e| e.to_string())?;
    Ok((sc, run_id, key))
}

/// How a process's node ended: the node whenever it ran, so that a process stopped half-way
/// can still write what it has (the world its result so far, issue 13), and why it stopped.
pub struct Served<N> {
    pub node: Option<N>,
    pub end: Result<(), Stopped>,
}

/// Why a node stopped before its run was over.
#[derive(Debug)]
pub enum Stopped {
    /// SIGINT or SIGTERM (Ctrl-C, or the launcher stopping the run): exit 130.
    Interrupted,
    /// Anything else (a missed deadline, a transport error, a bad checkpoint): exit 1.
    Failed(String),
}

impl Stopped {
    /// The process's last words on standard error (the launcher reads them) and its exit code.
    pub fn exit(&self) -> std::process::ExitCode {
        std::process::ExitCode::from(self.say())
    }

    /// Write the last words on standard error; the exit code (130 interrupted, else 1).
    pub fn say(&self) -> u8 {
        // not eprintln!, which panics when the log cannot be written (a full disk)
        use std::io::Write;
        let mut err = std::io::stderr().lock();
        match self {
            Stopped::Interrupted => {
                let _ = writeln!(err, "interrupted");
                130
            }
            Stopped::Failed(e) => {
                let _ = writeln!(err, "error: {e}");
                1
            }
        }
    }
}

/// The rest of every process binary's `main` (the world's and the agents'): restore `node`
/// from this process's checkpoint when it resumes (`with` sets up checkpointing, `restore`
/// reads one), run it over iceoryx2 as a member holding `key`, and give it back with how the
/// run ended.
#[allow(clippy::too_many_arguments)]
pub fn serve<N: Node>(
    node: N,
    args: &ProcessArgs,
    key: RunKey,
    agents: usize,
    create_services: bool,
    timing: LoopTiming,
    with: impl FnOnce(N, PathBuf, u64) -> N,
    restore: impl FnOnce(N, &[u8]) -> Result<N, String>,
) -> Served<N> {
    let label = node.label();
    tracing::info!(
        "{label} started: pid {}, run {}, scenario {}{}",
        std::process::id(),
        args.run_id,
        args.scenario.display(),
        args.resume.map_or(String::new(), |m| format!(
            ", from the checkpoint of mission {m}"
        ))
    );
    let mut node = match args.checkpointed(node, &label, with, restore) {
        Ok(n) => n,
        Err(e) => {
            return Served {
                node: None,
                end: Err(Stopped::Failed(e)),
            }
        }
    };
    let end = match run_ipc(&mut node, args, key, agents, create_services, timing) {
        Ok(RunEnd::Done) => Ok(()),
        Ok(RunEnd::Interrupted) => Err(Stopped::Interrupted),
        Err(e) => Err(Stopped::Failed(e.to_string())),
    };
    let how = match &end {
        Ok(()) => "finished",
        Err(Stopped::Interrupted) => "interrupted",
        Err(Stopped::Failed(_)) => "failed",
    };
    tracing::info!("{label} {how}: {}", counters(&node));
    Served {
        node: Some(node),
        end,
    }
}

/// A node's final counters for its log, from its own status sample.
fn counters(node: &dyn Node) -> String {
    let Some((_, f)) = node.status() else {
        return String::new();
    };
    match crate::decode::<crate::messages::Status>(&f) {
        Ok((_, st)) => format!(
            "mission {} step {}, success {:.1} %, F2 nodes {}, demonstrations served {} \
             received {}, frames rejected {}",
            st.mission,
            st.step,
            100.0 * st.success_rate,
            st.codes,
            st.demos_served,
            st.demos_received,
            st.rejected_frames
        ),
        Err(e) => format!("(status unreadable: {e})"),
    }
}

/// Read a TOML file (a process's view of the scenario), errors naming the file.
pub fn read_toml<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// A run id is 1–16 hex digits.
pub fn parse_run_id(s: &str) -> Result<u64, BusError> {
    if s.is_empty() || s.len() > 16 {
        return Err(BusError::Config(format!(
            "run id {s:?}: 1 to 16 hex digits"
        )));
    }
    u64::from_str_radix(s, 16).map_err(|_| BusError::Config(format!("run id {s:?}: not hex")))
}

/// Log to standard error (the process's log file under a launch): a process's start and
/// its final counters (`info` of this module), a stop it sat out (`info` of `awake`), and `warn`
/// and above of everything else, unless
/// `RUST_LOG` says otherwise; iceoryx2's own warnings arrive through `tracing` too.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new(
            "warn,memas_bus::process=info,memas_bus::awake=info,memas_bridge=info",
        )
    });
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

/// Raise this process's soft limit of open files to its hard limit: the world opens ~40 file
/// descriptors per agent (iceoryx2 segments and event sockets of every service), so the
/// common soft limit of 1 024 would stop a launch near 25 agents. Returns the new soft limit.
pub fn raise_open_files_limit() -> u64 {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit read and write the one `rlimit` we own and pass by pointer;
    // it lives across both calls.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) != 0 {
            return 0;
        }
        if lim.rlim_cur < lim.rlim_max {
            let want = libc::rlimit {
                rlim_cur: lim.rlim_max,
                rlim_max: lim.rlim_max,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &want) == 0 {
                lim = want;
            }
        }
    }
    lim.rlim_cur
}

/// Install iceoryx2's SIGINT/SIGTERM catcher now, not when the node is made: a Ctrl-C that
/// reaches the job while this process is still starting (reading its models, restoring its
/// checkpoint) is kept, and its first wait ends the run with exit 130 (`RunEnd::Interrupted`),
/// where the signal's default action would have killed it half-made. The catcher is the one
/// the node's `HandleTerminationRequests` uses; this first look finds nothing to take, since
/// before it a signal kills the process.
fn catch_termination() {
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
}

/// Ask the kernel to send SIGTERM to this process when its parent (the launcher) dies, so no
/// process of a run outlives it; exits at once if the parent is already gone.
pub fn die_with_parent() {
    init_logging();
    // SAFETY: prctl(PR_SET_PDEATHSIG, sig) takes two integers and touches no memory of ours;
    // getppid has no preconditions; signal(SIGHUP, SIG_IGN) installs no handler of ours.
    // A closed terminal hangs up the whole job: the launcher catches SIGHUP and stops every
    // process with SIGTERM, so that the world still writes what was done; a child killed by
    // the hangup itself could not.
    let parent_gone = unsafe {
        libc::prctl(
            libc::PR_SET_PDEATHSIG,
            libc::SIGTERM as libc::c_ulong,
            0,
            0,
            0,
        );
        libc::signal(libc::SIGHUP, libc::SIG_IGN);
        libc::getppid() == 1
    };
    if parent_gone {
        std::process::exit(3);
    }
}

/// Run `node` over iceoryx2 in the run of `args` as a member holding `key`, for a run with
/// `agents` agents. The world (`create_services`) creates every service first, with QoS sized
/// for `agents`.
pub fn run_ipc(
    node: &mut dyn Node,
    args: &ProcessArgs,
    key: RunKey,
    agents: usize,
    create_services: bool,
    timing: LoopTiming,
) -> Result<RunEnd, BusError> {
    let cfg = crate::ipc::load_domain_config(&args.iox_config, &args.run_id, args.domain)?;
    let mut t = IpcTransport::new(
        &cfg,
        &args.run_id,
        &node.label(),
        agents,
        timing,
        Membership::Member(key),
    )?;
    if create_services {
        t.create_all()?;
    }
    match &args.record {
        None => t.run(node),
        Some(path) => {
            let header = crate::record::LogHeader::new(&args.run_id, &node.label());
            let mut log = crate::record::LogWriter::create(path, &header)
                .map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?;
            t.run(&mut crate::record::Recorded::new(node, &mut log))
        }
    }
}

/// How often a process still setting up says so ([`setting_up`]).
pub const BEAT: std::time::Duration = std::time::Duration::from_secs(1);

/// Run `work` — an agent training its candidate models before its loop starts, which may
/// take longer than the start barrier's `startup_s` — while a thread of this process says on
/// `topic`, every [`BEAT`], that it is still setting up: `beat(k)` for k = 1, 2, …, a frame
/// under the run's key whose count only this process can raise, so the world's barrier
/// takes a larger count for progress and a replayed one for nothing. Without a transport
/// (a bad config) the work runs all the same and the barrier's deadline decides.
#[allow(clippy::too_many_arguments)]
pub fn setting_up<T>(
    args: &ProcessArgs,
    key: &RunKey,
    agents: usize,
    timing: LoopTiming,
    label: &str,
    topic: crate::Topic,
    beat: impl Fn(u64) -> Vec<u8> + Sync,
    work: impl FnOnce() -> T,
) -> T {
    use std::sync::atomic::{AtomicBool, Ordering};
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| {
            let transport =
                crate::ipc::load_domain_config(&args.iox_config, &args.run_id, args.domain)
                    .and_then(|cfg| {
                        IpcTransport::new(
                            &cfg,
                            &args.run_id,
                            &format!("{label}-setup"),
                            agents,
                            // the run's own: a run without doorbells rings none
                            timing,
                            Membership::Member(key.clone()),
                        )
                    });
            let mut t = match transport {
                Ok(t) => t,
                Err(e) => {
                    tracing::warn!("{label}: no signs of life while it sets up: {e}");
                    return;
                }
            };
            let mut k = 0;
            let mut next = std::time::Instant::now();
            while !done.load(Ordering::SeqCst) {
                if std::time::Instant::now() >= next {
                    k += 1;
                    if let Err(e) = t.send(topic, &beat(k)) {
                        tracing::warn!("{label}: a sign of life not sent: {e}");
                        return;
                    }
                    next += BEAT;
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        });
        // the beats stop however `work` ends: a panic in it must not leave them going, the
        // process alive and the barrier open
        struct Done<'a>(&'a AtomicBool);
        impl Drop for Done<'_> {
            fn drop(&mut self) {
                self.0.store(true, Ordering::SeqCst);
            }
        }
        let _done = Done(&done);
        work()
    })
}

/// Is process `pid` alive (and not a zombie)?
pub fn pid_alive(pid: u64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => !s
            .rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// What /proc says about a process: CPU time and memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProcStats {
    /// User + system CPU time, in clock ticks ([`clock_ticks_per_second`]).
    pub cpu_ticks: u64,
    /// Resident memory now and at its peak (VmRSS, VmHWM), KiB.
    pub rss_kib: u64,
    pub peak_rss_kib: u64,
}

/// Read `/proc/<pid>/stat` and `/proc/<pid>/status`; `None` once the process is gone.
pub fn proc_stats(pid: u64) -> Option<ProcStats> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // fields after the command name "(…)": state is field 3, utime 14, stime 15
    let rest: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks = |k: usize| rest.get(k - 3).and_then(|v| v.parse::<u64>().ok());
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    Some(ProcStats {
        cpu_ticks: ticks(14)? + ticks(15)?,
        rss_kib: kib_field(&status, "VmRSS:").unwrap_or(0),
        peak_rss_kib: kib_field(&status, "VmHWM:").unwrap_or(0),
    })
}

/// How old [`own_peak_rss_kib`]'s answer may be.
pub const PEAK_RSS_EVERY: std::time::Duration = std::time::Duration::from_millis(100);

/// The peak resident memory of this process (VmHWM), KiB, as read at most
/// [`PEAK_RSS_EVERY`] ago; 0 if /proc cannot say. The agents report it at every mission end,
/// and a read of /proc/self/status costs about 20 µs on the project's machine: at Fig. 4's
/// dozen steps a mission, six navigators reading it at each end took a fifth of a run in one
/// process.
pub fn own_peak_rss_kib() -> u64 {
    static LAST: std::sync::Mutex<Option<(std::time::Instant, u64)>> = std::sync::Mutex::new(None);
    let mut last = LAST.lock().unwrap_or_else(|p| p.into_inner());
    match *last {
        Some((at, kib)) if at.elapsed() < PEAK_RSS_EVERY => kib,
        _ => {
            let kib = read_own_peak_rss_kib();
            *last = Some((std::time::Instant::now(), kib));
            kib
        }
    }
}

fn read_own_peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| kib_field(&s, "VmHWM:"))
        .unwrap_or(0)
}

/// The value of the `key` line (`VmHWM:   1234 kB`) of a /proc key-value file, KiB.
fn kib_field(text: &str, key: &str) -> Option<u64> {
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

/// The proportional set size of process `pid` (`Pss` of /proc/<pid>/smaps_rollup), KiB: its
/// resident memory with every shared page divided among the processes that map it, so the
/// sum over the processes of a run is the memory the run really holds.
pub fn pss_kib(pid: u64) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    kib_field(&s, "Pss:")
}

/// The kernel's clock ticks per second (`_SC_CLK_TCK`, the unit of [`ProcStats::cpu_ticks`]).
pub fn clock_ticks_per_second() -> u64 {
    // SAFETY: sysconf takes an integer name and touches no memory of ours.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as u64
    } else {
        100
    }
}

/// The CPU time the calling thread has used (`CLOCK_THREAD_CPUTIME_ID`); zero if the kernel
/// does not say. A system call, not a vDSO read: [`crate::awake`] reads it sparingly.
pub fn thread_cpu_time() -> std::time::Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec, which we own, and nothing else.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if r != 0 || t.tv_sec < 0 || !(0..1_000_000_000).contains(&t.tv_nsec) {
        return std::time::Duration::ZERO;
    }
    std::time::Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// The CPUs the calling thread may run on (its affinity mask), lowest first; empty if the
/// kernel does not say.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a cpu_set_t is plain bits, valid zeroed; sched_getaffinity(0, …) writes at most
    // the size we pass into the one set we own, and CPU_ISSET reads within it for indices
    // below CPU_SETSIZE.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Keep the calling thread on `cpu` — and so every thread and process it starts from now on,
/// which inherit its mask.
pub fn pin_this_thread(cpu: usize) -> Result<(), String> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(format!("no CPU {cpu}"));
    }
    // SAFETY: as in allowed_cpus: one zeroed set we own, CPU_SET within its bounds (checked
    // above), and sched_setaffinity(0, …) reads only that set.
    let r = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if r == 0 {
        Ok(())
    } else {
        Err(format!(
            "keeping a thread on CPU {cpu}: {}",
            std::io::Error::last_os_error()
        ))
    }
}

/// Ask process `pid` to terminate (SIGTERM); a clean shutdown for iceoryx2 nodes.
pub fn terminate(pid: u32) {
    // SAFETY: kill(2) takes a pid and a signal number and touches no memory of ours.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGTERM);
    }
}

#[cfg(test)]
mod tests;
