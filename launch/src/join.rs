//! A host's share of a run started on that host (issue 15): `memas join`, run there by the
//! host's `start` command in the hosts file (`["ssh", "b.example", "memas", "join"]`), takes a
//! ticket from the launcher on its standard input — the run id and key, the scenario, the hosts
//! file and the files the scenario reads — starts the host's bridge and processes in the
//! host's own iceoryx2 domain, and reports on its standard output what it started and how each
//! ended. The launcher supervises them through those reports as it does its own children;
//! the end of the launcher's side of the pipe (its exit, a lost ssh connection) stops the
//! share, as SIGINT and SIGTERM do, and the join leaves no process and no shared memory.
//!
//! The protocol, a line each, after the ticket:
//! - launcher → join: the ticket (one JSON line), then the bytes of each shipped file in turn;
//!   then nothing until the end of the stream, which means stop;
//! - join → launcher: `spawned LABEL ROLE ID PID`, … `ready`, then `exited LABEL STATUS WORDS`
//!   (STATUS: the raw wait status; WORDS: the last line of its log) as processes end, or
//!   `error CODE MESSAGE` if the share could not start (CODE: its exit code, 2 for a config
//!   error); a line of no report is ignored (and quoted if the start fails); and, once stopped, `checkpoints LABEL M …`,
//!   the missions of each process's checkpoints, from which a restart goes on.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::hosts::Hosts;
use crate::procs::{
    bin_dir, clean_domains, describe_status, reap, stop_all, Proc, Reports, Running, Share,
};
use crate::scenario::Scenario;
use crate::Failure;

/// The version of the ticket: a join of another build refuses a ticket it cannot read.
const TICKET_VERSION: u32 = 1;
/// How long the launcher waits for a host's share to be up.
const START_WAIT: Duration = Duration::from_secs(120);
/// The most a ticket line may hold (the scenario and the hosts file).
const TICKET_MAX: u64 = 1 << 20;

/// What the launcher hands a host's join.
#[derive(Debug, Serialize, Deserialize)]
struct Ticket {
    version: u32,
    run_id: String,
    key: String,
    /// The host's domain.
    domain: usize,
    /// The run's resolved scenario (its file paths rewritten by the join to the shipped files).
    scenario: String,
    hosts: Hosts,
    /// Going on from the checkpoints of this mission, in the share's own folder (a restart).
    resume: Option<u64>,
    /// The text of the hosts file's zenoh configuration.
    zenoh_config: Option<String>,
    files: Vec<Shipped>,
}

/// A file the scenario reads, sent after the ticket line.
#[derive(Debug, Serialize, Deserialize)]
struct Shipped {
    /// The scenario key that names it (or its folder).
    key: String,
    /// Its file name.
    name: String,
    len: u64,
}

/// The keys of the files a scenario reads, and for each whether it names a folder of the
/// predators' networks: with its path in `sc`.
fn file_keys(sc: &Scenario) -> Vec<(&'static str, bool, String)> {
    use memas_agents::scenario::PredatorPolicy;
    let mut v = Vec::new();
    let frozen = sc.predator.policy == PredatorPolicy::Frozen;
    if !sc.predator.checkpoints.is_empty()
        && (frozen || sc.navigator.prediction.needs(0..sc.navigators).checkpoints)
    {
        v.push((
            "predator.checkpoints",
            true,
            sc.predator.checkpoints.clone(),
        ));
    }
    if sc.predator.switch_at > 0 {
        v.push(("predator.switch_to", true, sc.predator.switch_to.clone()));
    }
    if sc.navigator.prediction.needs(0..sc.navigators).data {
        v.push((
            "navigator.prediction.data",
            false,
            sc.navigator.prediction.data.clone(),
        ));
    }
    v
}

/// Refuse what a run with joined hosts cannot do yet, naming it; before anything starts.
pub fn check(hosts: &Hosts, sc: &Scenario, record: bool) -> Result<(), Failure> {
    let Some(d) = (0..hosts.hosts.len()).find(|&d| hosts.joined(d)) else {
        return Ok(());
    };
    let name = &hosts.hosts[d].name;
    let no = |what: &str| {
        Err(Failure::Config(format!(
            "{}: host {name:?} is started by its own command: {what} not yet with such a host",
            hosts.file.display()
        )))
    };
    use memas_agents::scenario::PredatorPolicy;
    if record {
        return no("--record (each host would keep its message logs)");
    }
    if sc.predator.policy == PredatorPolicy::Learn || !sc.predator.record.is_empty() {
        return no("predators that write files (predator.policy = \"learn\", predator.record)");
    }
    Ok(())
}

/// The start command of host `d`, `{memas}` replaced by this `memas`.
fn start_command(hosts: &Hosts, d: usize) -> Result<Command, Failure> {
    let exe = std::env::current_exe().map_err(|e| Failure::Io(format!("own path: {e}")))?;
    let argv: Vec<String> = hosts.hosts[d]
        .start
        .iter()
        .map(|a| a.replace("{memas}", &exe.to_string_lossy()))
        .collect();
    let mut c = Command::new(&argv[0]);
    c.args(&argv[1..]);
    Ok(c)
}

/// What the join's reader thread hands the launcher until the share is up.
enum Said {
    Spawned(Proc),
    Ready,
    /// Its share could not start: a config error (exit 2) or another, and why.
    Error(bool, String),
    /// A line that is no report (a login shell's greeting, say): kept for the error message.
    Other(String),
    Ended,
}

/// The ticket of host `d` (its JSON line), and the bytes of the files it ships.
fn ticket(
    hosts: &Hosts,
    d: usize,
    sc: &Scenario,
    run_id: &str,
    key: &memas_bus::auth::RunKey,
    resume: Option<u64>,
) -> Result<(String, Vec<Vec<u8>>), Failure> {
    let mut shipped = Vec::new();
    let mut bytes = Vec::new();
    for (k, folder, path) in file_keys(sc) {
        let files: Vec<PathBuf> = if folder {
            (0..sc.predators)
                .map(|i| memas_agents::store::predator_path(Path::new(&path), i))
                .collect()
        } else {
            vec![PathBuf::from(&path)]
        };
        for f in files {
            let b =
                std::fs::read(&f).map_err(|e| Failure::Io(format!("{k}: {}: {e}", f.display())))?;
            shipped.push(Shipped {
                key: k.into(),
                name: f.file_name().unwrap_or_default().to_string_lossy().into(),
                len: b.len() as u64,
            });
            bytes.push(b);
        }
    }
    let zenoh_config = match &hosts.zenoh_config {
        Some(p) => Some(
            std::fs::read_to_string(p).map_err(|e| Failure::Io(format!("{}: {e}", p.display())))?,
        ),
        None => None,
    };
    let ticket = Ticket {
        version: TICKET_VERSION,
        run_id: run_id.into(),
        key: key.to_hex(),
        domain: d,
        scenario: sc.to_toml(),
        hosts: hosts.clone(),
        resume,
        zenoh_config,
        files: shipped,
    };
    let line = serde_json::to_string(&ticket).map_err(|e| Failure::Io(e.to_string()))?;
    Ok((line, bytes))
}

/// The launcher's side: start host `d`'s share with its start command, hand it the ticket,
/// and wait until it is up. Returns the join (a child of this process, role `join`, whose end
/// is a link lost) and each process it started, watched through its reports.
pub(crate) fn start(
    hosts: &Hosts,
    d: usize,
    sc: &Scenario,
    run_id: &str,
    key: &memas_bus::auth::RunKey,
    logs: &Path,
    resume: Option<u64>,
) -> Result<Vec<Proc>, Failure> {
    use std::os::unix::process::CommandExt;
    let name = hosts.hosts[d].name.clone();
    let label = format!("join-{name}");
    let log_path = logs.join(format!("{label}.log"));
    // what it is handed, read before anything starts
    let (line, bytes) = ticket(hosts, d, sc, run_id, key, resume)?;
    let log = crate::procs::open_log(logs, &label)?;
    let mut c = start_command(hosts, d)?;
    // a process group of its own, as on another machine: Ctrl-C reaches the launcher, which
    // stops the share through the join's standard input
    c.process_group(0);
    let mut child = c
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .map_err(|e| {
            Failure::Io(format!(
                "host {name}: start {:?}: {e}",
                hosts.hosts[d].start
            ))
        })?;
    let mut stdin = child.stdin.take().expect("piped");
    let out = child.stdout.take().expect("piped");
    let reports = Arc::new(Reports::default());
    let (tx, rx) = mpsc::channel();
    {
        let (reports, name) = (reports.clone(), name.clone());
        std::thread::spawn(move || read_reports(out, &name, reports, tx));
    }
    // the ticket from a thread: a command that does not read it (a prompt, a wrapper) holds
    // the launcher no longer than the wait below; its standard input comes back with `ready`
    // and stays open (its end means stop)
    let (back_tx, back_rx) = mpsc::channel();
    std::thread::spawn(move || {
        let written = (|| -> std::io::Result<()> {
            stdin.write_all(line.as_bytes())?;
            stdin.write_all(b"\n")?;
            for b in &bytes {
                stdin.write_all(b)?;
            }
            stdin.flush()
        })();
        let _ = back_tx.send(written.map(|()| stdin));
    });
    let mut procs = vec![Proc::here(label, "join", d, child, Some(name.clone()))];
    let t0 = Instant::now();
    let interrupted = crate::signals::interrupted();
    let mut noise: Option<String> = None;
    let fail = |procs: &mut Vec<Proc>, config: bool, m: String, noise: &Option<String>| {
        stop_all(procs);
        let last = crate::procs::last_line(&log_path);
        let mut m = format!("host {name}: {m}");
        if !last.is_empty() {
            m.push_str(&format!(" (its log: {last})"));
        }
        if let Some(n) = noise {
            m.push_str(&format!(" (it printed {n:?})"));
        }
        Err(if config {
            Failure::Config(m)
        } else {
            Failure::Io(m)
        })
    };
    loop {
        if interrupted.load(Ordering::Relaxed) {
            stop_all(&mut procs);
            return Err(Failure::Interrupted(format!(
                "interrupted while host {name}'s share started: every process was stopped"
            )));
        }
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Said::Spawned(p)) => procs.push(p),
            Ok(Said::Other(l)) => noise = Some(l),
            Ok(Said::Ready) => {
                // it said `ready` once it had read the whole ticket
                match back_rx.recv_timeout(Duration::from_secs(10)) {
                    Ok(Ok(stdin)) => {
                        if let Running::Here(c) = &mut procs[0].run {
                            c.stdin = Some(stdin);
                        }
                        return Ok(procs);
                    }
                    Ok(Err(e)) => {
                        return fail(&mut procs, false, format!("its ticket: {e}"), &noise)
                    }
                    Err(_) => {
                        return fail(&mut procs, false, "its ticket was not taken".into(), &noise)
                    }
                }
            }
            Ok(Said::Error(config, m)) => return fail(&mut procs, config, m, &noise),
            Ok(Said::Ended) | Err(mpsc::RecvTimeoutError::Disconnected) => {
                let m = match back_rx.try_recv() {
                    Ok(Err(e)) => format!("its start command took no ticket: {e}"),
                    _ => "its join ended before its share was up".into(),
                };
                return fail(&mut procs, false, m, &noise);
            }
            Err(mpsc::RecvTimeoutError::Timeout) if t0.elapsed() > START_WAIT => {
                let m = format!("its share was not up within {} s", START_WAIT.as_secs());
                return fail(&mut procs, false, m, &noise);
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
        }
    }
}

/// The launcher's reader of a join's reports: its processes until `ready` (through `tx`), then
/// their exits into `reports`, until the join's output ends. A line it cannot read ends the
/// join's word (a join of another build, or not a join at all).
fn read_reports(
    out: std::process::ChildStdout,
    host: &str,
    reports: Arc<Reports>,
    tx: mpsc::Sender<Said>,
) {
    for line in BufReader::new(out).lines() {
        let Ok(line) = line else { break };
        let f: Vec<&str> = line.splitn(5, ' ').collect();
        let said = match f.as_slice() {
            ["spawned", label, role, id, pid] => {
                let role = match *role {
                    "navigator" => "navigator",
                    "predator" => "predator",
                    "bridge" => "bridge",
                    _ => break,
                };
                let (Ok(id), Ok(pid)) = (id.parse(), pid.parse()) else {
                    break;
                };
                Some(Said::Spawned(Proc {
                    label: label.to_string(),
                    role,
                    id,
                    pid,
                    run: Running::There(reports.clone()),
                    exited: None,
                    host: Some(host.to_string()),
                }))
            }
            ["ready"] => Some(Said::Ready),
            ["checkpoints", label, rest @ ..] => {
                let missions = rest.join(" ");
                let missions = missions.split_whitespace().map(str::parse::<u64>);
                let Ok(missions) = missions.collect::<Result<_, _>>() else {
                    break;
                };
                reports
                    .checkpoints
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(label.to_string(), missions);
                None
            }
            ["error", code, ..] => {
                let m = line.splitn(3, ' ').nth(2).unwrap_or("").to_string();
                Some(Said::Error(*code == "2", m))
            }
            ["error"] => Some(Said::Error(false, String::new())),
            ["exited", label, raw, rest @ ..] => {
                use std::os::unix::process::ExitStatusExt;
                let Ok(raw) = raw.parse::<i32>() else { break };
                let words = rest.join(" ");
                reports
                    .exits
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(
                        label.to_string(),
                        (std::process::ExitStatus::from_raw(raw), words),
                    );
                None
            }
            _ => Some(Said::Other(line.chars().take(200).collect())),
        };
        if let Some(s) = said {
            let _ = tx.send(s);
        }
    }
    reports.ended.store(true, Ordering::SeqCst);
    let _ = tx.send(Said::Ended);
}

/// `memas join [--dir DIR]`: take a ticket on standard input, run this host's share of the
/// run in `DIR` (default: a folder of the run and host under the temporary folder) until the
/// launcher's side ends or SIGINT/SIGTERM, and report on standard output.
pub fn join(dir: Option<&Path>) -> Result<(), Failure> {
    let interrupted = crate::signals::interrupted();
    let mut input = BufReader::new(std::io::stdin());
    let r = run_share(dir, &mut input, &interrupted);
    if let Err(e) = &r {
        say(&format!(
            "error {} {}",
            e.exit_code(),
            e.to_string().replace('\n', " ")
        ));
    }
    r
}

/// Say a line to the launcher; a launcher gone is seen on standard input.
fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

/// Read the ticket and the shipped files from `input`.
fn read_ticket(input: &mut impl BufRead) -> Result<(Ticket, Vec<Vec<u8>>), Failure> {
    let bad = |m: String| Failure::Config(format!("the ticket: {m}"));
    let mut line = String::new();
    input
        .take(TICKET_MAX)
        .read_line(&mut line)
        .map_err(|e| bad(e.to_string()))?;
    if !line.ends_with('\n') {
        return Err(bad(format!(
            "no whole line on standard input (at most {TICKET_MAX} bytes): is this `memas join` \
             started by `memas launch --hosts`?"
        )));
    }
    let t: Ticket = serde_json::from_str(&line).map_err(|e| bad(e.to_string()))?;
    if t.version != TICKET_VERSION {
        return Err(bad(format!(
            "version {} (this memas reads {TICKET_VERSION}): the same build on every host",
            t.version
        )));
    }
    if t.run_id.is_empty() || !t.run_id.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(bad(format!("run id {:?}", t.run_id)));
    }
    if t.domain == 0 || t.domain >= t.hosts.hosts.len() {
        return Err(bad(format!("domain {}", t.domain)));
    }
    let mut files = Vec::new();
    for f in &t.files {
        let known = [
            "predator.checkpoints",
            "predator.switch_to",
            "navigator.prediction.data",
        ];
        let plain =
            !f.name.is_empty() && f.name != "." && f.name != ".." && !f.name.contains(['/', '\0']);
        if !known.contains(&f.key.as_str()) || !plain {
            return Err(bad(format!("a file {:?} of {:?}", f.name, f.key)));
        }
        let mut b = Vec::new();
        input
            .take(f.len)
            .read_to_end(&mut b)
            .map_err(|e| bad(e.to_string()))?;
        if b.len() as u64 != f.len {
            return Err(bad(format!(
                "{} ends after {} of {} bytes",
                f.name,
                b.len(),
                f.len
            )));
        }
        files.push(b);
    }
    Ok((t, files))
}

fn run_share(
    dir: Option<&Path>,
    input: &mut BufReader<std::io::Stdin>,
    interrupted: &AtomicBool,
) -> Result<(), Failure> {
    let io = |e: std::io::Error| Failure::Io(e.to_string());
    let (t, bytes) = read_ticket(input)?;
    let key = memas_bus::auth::RunKey::from_hex(&t.key)
        .map_err(|e| Failure::Config(format!("the ticket's key: {e}")))?;
    let d = t.domain;
    // the scenario, and the hosts checked as a hosts file is (a host's name names a folder)
    let mut sc = crate::scenario::parse_stored(&t.scenario)
        .map_err(|e| Failure::Config(format!("the ticket's scenario: {e}")))?;
    t.hosts
        .validate(sc.navigators, sc.predators)
        .map_err(|e| Failure::Config(format!("the ticket's hosts: {e}")))?;
    check(&t.hosts, &sc, false)?;
    let host = t.hosts.hosts[d].name.clone();
    let dir = match dir {
        Some(p) => p.to_path_buf(),
        None => std::env::temp_dir()
            .join("memas-join")
            .join(format!("{}-{host}", t.run_id)),
    };
    for sub in ["config", "logs", "files"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(io)?;
    }
    {
        // the share's folder is this user's alone (a shared temporary folder)
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).map_err(io)?;
    }
    // each file the scenario reads, here
    for (f, b) in t.files.iter().zip(&bytes) {
        let folder = dir.join("files").join(&f.key);
        std::fs::create_dir_all(&folder).map_err(io)?;
        crate::output::write_atomic(&folder.join(&f.name), b).map_err(io)?;
        let at = folder.to_string_lossy().to_string();
        match f.key.as_str() {
            "predator.checkpoints" => sc.predator.checkpoints = at,
            "predator.switch_to" => sc.predator.switch_to = at,
            _ => sc.navigator.prediction.data = folder.join(&f.name).to_string_lossy().into(),
        }
    }
    crate::scenario::check_files(&sc)?;
    let scenario = dir.join("config").join("scenario.toml");
    crate::output::write_atomic(&scenario, sc.to_toml().as_bytes()).map_err(io)?;
    let mut hosts = t.hosts.clone();
    hosts.zenoh_config = match &t.zenoh_config {
        Some(text) => {
            let p = dir.join("config").join("zenoh.json5");
            crate::output::write_atomic(&p, text.as_bytes()).map_err(io)?;
            Some(p)
        }
        None => None,
    };
    let mine = hosts.agents_on(d);
    let every = sc.runtime.checkpoint_every;
    let ckpt = dir.join("ckpt");
    match t.resume {
        // a fresh start: checkpoints left in this folder are of another run, or of none
        None => match std::fs::remove_dir_all(&ckpt) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(e)),
            _ => {}
        },
        // the run goes on from mission m: this host's processes must have it
        Some(m) => {
            for &i in &mine {
                let label = memas_world::process::agent_label(sc.navigators, i);
                if !memas_bus::files::checkpoint_missions(&ckpt, &label).contains(&m) {
                    return Err(Failure::Config(format!(
                        "host {host} has no checkpoint of mission {m} for {label} in {} (the \
                         run goes on from there; was this host's share in another folder?)",
                        ckpt.display()
                    )));
                }
            }
        }
    }
    let bins = bin_dir()?;
    let run_id = t.run_id.as_str();
    crate::run_files::clean_dead_runs(run_id);
    let (_, iox_config) = crate::run_files::write_run_config(&dir, run_id)?;
    let cfg = memas_bus::ipc::load_domain_config(&iox_config, run_id, d)
        .map_err(|e| Failure::Config(e.to_string()))?;
    let prefix = memas_bus::ipc::domain_prefix(run_id, d);
    // the domain's first node is this one's, so its node-id counter is made owner-only
    // before any child starts (as the launcher does for its own); from here on, every way
    // out goes through the clean-up at the end
    let first = memas_bus::ipc::IpcTransport::new(
        &cfg,
        run_id,
        &format!("join-{host}"),
        sc.agents(),
        memas_bus::LoopTiming::default(),
        memas_bus::ipc::Membership::Observer,
    );
    let _first = match first {
        Ok(f) => f,
        Err(e) => {
            clean_domains(&[(d, cfg)], &prefix);
            return Err(Failure::Io(e.to_string()));
        }
    };
    crate::run_files::owner_only(&prefix);
    let share = Share {
        bins,
        scenario,
        run_id,
        iox_config,
        logs: dir.join("logs"),
        record: None,
        checkpoints: (every > 0).then(|| (ckpt.clone(), every)),
        resume: t.resume,
        navigators: sc.navigators,
        hosts: Some(&hosts),
    };
    // the launcher's side of standard input: its end means stop
    let gone = Arc::new(AtomicBool::new(false));
    {
        let gone = gone.clone();
        let mut rest = std::mem::replace(input, BufReader::new(std::io::stdin()));
        std::thread::spawn(move || {
            let _ = std::io::copy(&mut rest, &mut std::io::sink());
            gone.store(true, Ordering::SeqCst);
        });
    }
    let mut procs: Vec<Proc> = Vec::new();
    let started = (|| -> Result<(), Failure> {
        procs.extend(share.bridge(d, &key)?);
        for &i in &mine {
            procs.push(share.agent(i, &key)?);
        }
        Ok(())
    })();
    for p in &procs {
        say(&format!(
            "spawned {} {} {} {}",
            p.label, p.role, p.id, p.pid
        ));
    }
    if started.is_ok() {
        say("ready");
        eprintln!(
            "memas join: host {host}'s share of run {run_id} ({} processes) in {}",
            procs.len(),
            dir.display()
        );
    }
    let mut told = vec![false; procs.len()];
    let tell = |procs: &[Proc], told: &mut Vec<bool>| {
        use std::os::unix::process::ExitStatusExt;
        for (p, t) in procs.iter().zip(told.iter_mut()) {
            if let (Some(st), false) = (p.exited, *t) {
                let words = p.last_words(&share.logs).replace('\n', " ");
                say(&format!("exited {} {} {words}", p.label, st.into_raw()));
                eprintln!("{} ended: {}", p.label, describe_status(st));
                *t = true;
            }
        }
    };
    while started.is_ok() && !interrupted.load(Ordering::Relaxed) && !gone.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
        reap(&mut procs);
        tell(&procs, &mut told);
    }
    stop_all(&mut procs);
    tell(&procs, &mut told);
    for p in procs.iter().filter(|p| p.role != "bridge") {
        let m: Vec<String> = p
            .checkpoint_missions(&ckpt)
            .iter()
            .map(u64::to_string)
            .collect();
        say(&format!("checkpoints {} {}", p.label, m.join(" ")));
    }
    drop(_first);
    clean_domains(&[(d, cfg)], &prefix);
    started?;
    if interrupted.load(Ordering::Relaxed) {
        return Err(Failure::Interrupted(
            "interrupted: host's share stopped".into(),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticket_with(hosts: Hosts, files: Vec<Shipped>) -> String {
        let t = Ticket {
            version: TICKET_VERSION,
            run_id: "0123456789ab".into(),
            key: "00".repeat(32),
            domain: 1,
            scenario: String::new(),
            hosts,
            resume: None,
            zenoh_config: None,
            files,
        };
        serde_json::to_string(&t).unwrap() + "\n"
    }

    fn two_hosts() -> Hosts {
        let h = |name: &str| crate::hosts::Host {
            name: name.into(),
            listen: vec![],
            connect: vec![],
            start: vec![],
        };
        Hosts {
            file: PathBuf::from("h.toml"),
            hosts: vec![h("a"), h("b")],
            placement: vec![0, 0, 1],
            zenoh_config: None,
            router: vec![],
        }
    }

    #[test]
    fn a_ticket_names_no_file_outside_its_folder_and_carries_all_it_says() {
        let read = |text: String| read_ticket(&mut std::io::Cursor::new(text.into_bytes()));
        let file = |name: &str| Shipped {
            key: "predator.checkpoints".into(),
            name: name.into(),
            len: 3,
        };
        for bad in ["../x", "a/b", "..", ""] {
            let e = read(ticket_with(two_hosts(), vec![file(bad)])).unwrap_err();
            assert!(e.to_string().contains("a file"), "{bad:?}: {e}");
        }
        let e = read(ticket_with(two_hosts(), vec![file("predator-0.ckpt")]) + "ab")
            .unwrap_err()
            .to_string();
        assert!(e.contains("ends after 2 of 3 bytes"), "{e}");
        let (t, files) =
            read(ticket_with(two_hosts(), vec![file("predator-0.ckpt")]) + "abc").unwrap();
        assert_eq!((t.domain, files), (1, vec![b"abc".to_vec()]));
        let e = read("no ticket".into()).unwrap_err().to_string();
        assert!(e.contains("no whole line"), "{e}");
    }

    #[test]
    fn a_tickets_hosts_are_checked_as_a_hosts_file_is() {
        let mut h = two_hosts();
        assert!(h.validate(1, 1).is_ok());
        h.hosts[1].name = "../b".into();
        assert!(h.validate(1, 1).unwrap_err().contains("letters, digits"));
        let mut h = two_hosts();
        h.placement = vec![0, 1];
        assert!(h.validate(1, 1).unwrap_err().contains("places 2 processes"));
        let mut h = two_hosts();
        h.hosts[1].start = vec!["ssh".into()];
        h.hosts[1].listen = vec!["tcp/10.0.0.2:0".into()];
        assert!(h.validate(1, 1).unwrap_err().contains("port 0"));
    }
}
