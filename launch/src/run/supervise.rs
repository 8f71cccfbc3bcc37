//! Watching one start of a launch's processes until the run ends — the world finishes, a
//! process dies or a link between hosts is lost, or Ctrl-C — and saying how it ended, naming
//! the dead and, in the world's last words, each agent's pid and host.

use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use memas_world::process::WorldResult;

use crate::run::end::Stop;
use crate::run::iceoryx_files::owner_only;
use crate::run::procs::{describe_status, ended_on_ctrl_c, last_line, reap, Proc, PssPeaks};
use crate::Failure;

/// How one start of a launch ended (`supervise`).
pub(super) enum Ended {
    Finished(Box<WorldResult>),
    Stopped(Stop),
}

/// The world's last line with each agent it names given its pid, and its host in a run
/// over hosts ("waiting for predator-1 (pid 4242, host b)"), so that whoever reads it knows
/// which process to look at (issue 29: the start barrier names the agents not heard from).
fn with_pid_and_host(line: &str, procs: &[Proc]) -> String {
    let mut out = line.to_string();
    for p in procs
        .iter()
        .filter(|p| p.role != "bridge" && p.role != "world")
    {
        let named = match &p.host {
            Some(h) => format!("{} (pid {}, host {h})", p.label, p.pid),
            None => format!("{} (pid {})", p.label, p.pid),
        };
        // whole labels only: navigator-1 is not the start of navigator-10
        let at: Vec<(usize, usize)> = out
            .match_indices(&p.label)
            .filter(|(i, m)| {
                !out[i + m.len()..]
                    .chars()
                    .next()
                    .is_some_and(|c| c.is_ascii_alphanumeric())
            })
            .map(|(i, m)| (i, m.len()))
            .collect();
        for (i, n) in at.into_iter().rev() {
            out.replace_range(i..i + n, &named);
        }
    }
    out
}

pub(super) fn read_result(path: &Path) -> Result<WorldResult, Failure> {
    let bytes = std::fs::read(path).map_err(|e| Failure::Io(format!("{}: {e}", path.display())))?;
    serde_json::from_slice(&bytes).map_err(|e| Failure::Io(format!("{}: {e}", path.display())))
}

/// A bridge, or a host's join: it serves until it is stopped, and one that ends before is a
/// link lost.
fn serves_until_stopped(p: &Proc) -> bool {
    p.role == "bridge" || p.role == "join"
}

/// Watch the processes of one start of a launch until the run ends, a process dies, or
/// Ctrl-C; samples memory and tightens file modes on the way.
#[allow(clippy::too_many_arguments)]
pub(super) fn supervise(
    procs: &mut [Proc],
    pss: &mut PssPeaks,
    interrupted: &std::sync::atomic::AtomicBool,
    prefix: &str,
    result_path: &Path,
    cfg: &memas_bus::ipc::Config,
    logs: &Path,
) -> Result<Ended, Failure> {
    let mut tightened = false;
    loop {
        std::thread::sleep(Duration::from_millis(20));
        pss.sample(procs);
        if !tightened {
            tightened = owner_only(prefix) > 0;
        }
        if interrupted.load(Ordering::Relaxed) {
            return Ok(Ended::Stopped(Stop::Interrupted));
        }
        reap(procs);
        // Ctrl-C reaches every process of the job at once: a child that has ended on it may
        // be seen before this process's own handler has set the flag
        if procs.iter().any(|p| p.exited.is_some_and(ended_on_ctrl_c))
            && set_within(interrupted, Duration::from_millis(300))
        {
            return Ok(Ended::Stopped(Stop::Interrupted));
        }
        let world_st = procs[0].exited;
        // an agent that died before the world finished (a bridge serves until it is stopped:
        // one that ends, however, is a link lost)
        if let Some(dead) = procs[1..].iter().find(|p| {
            p.exited
                .is_some_and(|s| !s.success() || serves_until_stopped(p))
        }) {
            return Ok(Ended::Stopped(Stop::AgentDied(died(dead, logs))));
        }
        if let Some(st) = world_st {
            return world_ended(st, procs, result_path, cfg, logs);
        }
    }
}

/// Does `flag` get set within `wait`?
fn set_within(flag: &std::sync::atomic::AtomicBool, wait: Duration) -> bool {
    let t0 = Instant::now();
    while !flag.load(Ordering::Relaxed) && t0.elapsed() < wait {
        std::thread::sleep(Duration::from_millis(10));
    }
    flag.load(Ordering::Relaxed)
}

/// What a process that ended before the world finished is said to have done: died, or
/// (a bridge or a join, which serve until they are stopped) lost a link; with its own last
/// words when it said why (a deadline names whom it waited for).
fn died(dead: &Proc, logs: &Path) -> String {
    let st = dead.exited.expect("exited");
    let why = dead.last_words(logs);
    let why = if why.starts_with("error:") {
        format!(" ({why})")
    } else {
        String::new()
    };
    if serves_until_stopped(dead) {
        format!(
            "lost a link between hosts: {} ended with {}{why}",
            dead.who(),
            describe_status(st)
        )
    } else {
        format!("{} died: {}{why}", dead.who(), describe_status(st))
    }
}

/// How the run ended when the world exited with `st`: finished (its result read once the
/// agents have read the shutdown), or failed — and then whether a process of the run died.
fn world_ended(
    st: std::process::ExitStatus,
    procs: &mut [Proc],
    result_path: &Path,
    cfg: &memas_bus::ipc::Config,
    logs: &Path,
) -> Result<Ended, Failure> {
    if st.success() {
        // wait for the agents to read the shutdown
        let t0 = Instant::now();
        // (a bridge serves until it is stopped)
        while procs[1..]
            .iter()
            .any(|p| p.exited.is_none() && !serves_until_stopped(p))
            && t0.elapsed() < Duration::from_secs(10)
        {
            reap(procs);
            std::thread::sleep(Duration::from_millis(10));
        }
        let r = read_result(result_path)?;
        return Ok(Ended::Finished(Box::new(r)));
    }
    // the world failed (a missed deadline, or it was killed): find out whether a process of
    // the run died
    let ours: Vec<(String, u32)> = procs.iter().map(|p| (p.label.clone(), p.pid)).collect();
    let nodes = memas_bus::ipc::list_nodes(cfg, false).unwrap_or_default();
    let mut dead = dead_of_run(&nodes, &ours);
    use std::os::unix::process::ExitStatusExt;
    if st.signal().is_some() && dead.is_empty() {
        dead.push(format!("world (pid {})", procs[0].pid));
    }
    let last = with_pid_and_host(&last_line(&logs.join("world.log")), procs);
    if dead.is_empty() {
        return Ok(Ended::Stopped(Stop::Failed(format!(
            "world exited with {}: {last}",
            describe_status(st)
        ))));
    }
    Ok(Ended::Stopped(Stop::AgentDied(format!(
        "dead: {} ({last})",
        dead.join(", ")
    ))))
}

/// The dead among a domain's `nodes` that are processes of this run: a node counts only when
/// its name and pid are those of a process the launcher started (`ours`: label, pid). A
/// SIGKILLed inspector's node (`memas top`), or a stranger's named like an agent, is nobody's
/// death (issue 29).
fn dead_of_run(nodes: &[memas_bus::ipc::NodeInfo], ours: &[(String, u32)]) -> Vec<String> {
    nodes
        .iter()
        .filter(|n| !n.alive)
        .filter(|n| {
            ours.iter()
                .any(|(label, pid)| *label == n.name && n.pid == Some(*pid))
        })
        .map(|n| format!("{} (pid {})", n.name, n.pid.unwrap_or(0)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::dead_of_run;
    use memas_bus::ipc::NodeInfo;

    #[test]
    fn only_the_runs_own_processes_count_as_its_dead() {
        let node = |name: &str, pid: u32, alive: bool| NodeInfo {
            name: name.into(),
            pid: Some(pid),
            alive,
            id: String::new(),
        };
        let ours = vec![("world".to_string(), 10), ("navigator-1".to_string(), 12)];
        let nodes = [
            node("world", 10, true),
            // a SIGKILLed `memas top`, and a stranger's node named like our agent
            node("inspector-99", 99, false),
            node("navigator-1", 4242, false),
            NodeInfo {
                name: "navigator-1".into(),
                pid: None,
                alive: false,
                id: String::new(),
            },
        ];
        assert!(dead_of_run(&nodes, &ours).is_empty());
        let nodes = [
            node("navigator-1", 12, false),
            node("inspector-99", 99, false),
        ];
        assert_eq!(dead_of_run(&nodes, &ours), ["navigator-1 (pid 12)"]);
    }

    use super::*;

    fn proc(label: &str, role: &'static str, pid: u32, host: Option<&str>) -> Proc {
        Proc {
            label: label.into(),
            role,
            id: 0,
            pid,
            run: crate::run::procs::Running::There(Default::default()),
            exited: None,
            host: host.map(str::to_string),
        }
    }

    #[test]
    fn the_worlds_error_names_each_agent_with_its_pid_and_host() {
        let procs = [
            proc("world", "world", 10, None),
            proc("navigator-1", "navigator", 11, None),
            proc("navigator-10", "navigator", 20, None),
            proc("predator-0", "predator", 12, Some("b")),
        ];
        let line = "error: deadline of 4 s missed at mission 0 step 0 (the start barrier: every agent's hello): waiting for \
                    navigator-1 (still setting up: 3 signs of life), navigator-10, predator-0";
        assert_eq!(
            with_pid_and_host(line, &procs),
            "error: deadline of 4 s missed at mission 0 step 0 (the start barrier: every agent's hello): waiting for \
             navigator-1 (pid 11) (still setting up: 3 signs of life), navigator-10 (pid 20), \
             predator-0 (pid 12, host b)"
        );
    }
}
