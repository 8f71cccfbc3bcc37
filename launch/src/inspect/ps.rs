//! `memas ps RUN_DIR`: one line per process of a live or finished run, from the processes'
//! status services (each keeps its latest sample), iceoryx2's node list and /proc.

use std::path::Path;
use std::time::Duration;

use memas_bus::codec::decode;
use memas_bus::ipc::{list_nodes, load_run_config, IpcTransport};
use memas_bus::messages::Status;
use memas_bus::process::{pid_alive, proc_stats};
use memas_bus::{LoopTiming, Topic};
use serde_json::{json, Value};

use crate::Failure;

/// A launch folder's `processes.json` (its run id, prefix and processes).
pub fn processes(dir: &Path) -> Result<Value, Failure> {
    let p = dir.join("processes.json");
    let bytes = std::fs::read(&p).map_err(|e| {
        Failure::Config(format!(
            "{}: not a launch folder ({}: {e})",
            dir.display(),
            p.display()
        ))
    })?;
    serde_json::from_slice(&bytes).map_err(|e| Failure::Io(format!("{}: {e}", p.display())))
}

/// An inspector's node in the run of a launch folder: no run key, so it reads (unchecked)
/// and cannot publish (docs/reliability.md); and the run's number of agents.
pub fn observer(dir: &Path, procs: &Value) -> Result<(IpcTransport, usize), Failure> {
    observer_in(dir, procs, 0)
}

/// [`observer`] in iceoryx2 domain `domain` of the run (a host's, in a run over hosts; 0: the
/// run's own).
pub fn observer_in(
    dir: &Path,
    procs: &Value,
    domain: usize,
) -> Result<(IpcTransport, usize), Failure> {
    let agents = agents_of(procs);
    let file = dir.join("config/iceoryx2.toml");
    let cfg = match domain {
        0 => load_run_config(&file),
        d => memas_bus::ipc::load_domain_config(&file, procs["run_id"].as_str().unwrap_or(""), d),
    }
    .map_err(|e| Failure::Io(e.to_string()))?;
    let t = IpcTransport::new(
        &cfg,
        procs["run_id"].as_str().unwrap_or(""),
        &format!("inspector-{}", std::process::id()),
        agents,
        LoopTiming::default(),
        memas_bus::ipc::Membership::Observer,
    )
    .map_err(|e| Failure::Io(e.to_string()))?;
    Ok((t, agents))
}

/// The agents among a run's processes (`processes.json`; not the world, nor a bridge).
pub(crate) fn agents_of(procs: &Value) -> usize {
    procs["processes"].as_array().map_or(0, |l| {
        l.iter()
            .filter(|p| p["role"] == "navigator" || p["role"] == "predator")
            .count()
    })
}

/// The rows of `memas ps` as JSON objects.
pub fn rows(dir: &Path) -> Result<Vec<Value>, Failure> {
    let procs = processes(dir)?;
    let list = procs["processes"].as_array().cloned().unwrap_or_default();
    let agents = agents_of(&procs);
    let cfg = load_run_config(&dir.join("config/iceoryx2.toml"))
        .map_err(|e| Failure::Io(e.to_string()))?;
    let nodes = list_nodes(&cfg, false).unwrap_or_default();
    let launcher_alive = list
        .iter()
        .filter(|p| p["remote"] != true)
        .any(|p| p["pid"].as_u64().is_some_and(pid_alive));
    let mut status: std::collections::HashMap<String, Status> = Default::default();
    if launcher_alive {
        if let Ok((mut t, _)) = observer(dir, &procs) {
            for (_, f) in t.peek(&Topic::statuses(agents), Duration::from_millis(800)) {
                if let Ok((_, st)) = decode::<Status>(&f) {
                    let name = if st.role == "world" {
                        "world".to_string()
                    } else {
                        format!("{}-{}", st.role, st.id)
                    };
                    status.insert(name, st);
                }
            }
        }
    }
    let summary = crate::files::read_json(&dir.join("summary.json"));
    let mut out = Vec::new();
    for p in &list {
        let name = p["name"].as_str().unwrap_or("?").to_string();
        let pid = p["pid"].as_u64().unwrap_or(0);
        let in_iox = nodes.iter().find(|n| n.name == name);
        // a process of a joined host runs on another machine: its pid is not this one's, and
        // it runs while the launcher does and has not recorded its end
        let remote = p["remote"] == true;
        let alive = if remote {
            launcher_alive && p["exit"].is_null()
        } else {
            pid_alive(pid) && in_iox.is_none_or(|n| n.alive)
        };
        let st = status.get(&name);
        let stats = if alive && !remote {
            proc_stats(pid)
        } else {
            None
        };
        let finished = summary.as_ref().and_then(|s| {
            s["agents"]
                .as_array()?
                .iter()
                .find(|a| a["agent"] == name.as_str())
                .cloned()
        });
        out.push(json!({
            "name": name,
            "pid": pid,
            "role": p["role"],
            "id": p["id"],
            "host": p["host"],
            "state": state(alive, &p["exit"]),
            "iceoryx2": in_iox.map(|n| if n.alive { "alive" } else { "dead" }),
            "exit": p["exit"],
            "mission": st.map(|s| s.mission),
            "step": st.map(|s| s.step),
            "success_rate": st.map(|s| s.success_rate).or_else(|| finished.as_ref().and_then(|f| f["fitness"].as_f64())),
            "f2_nodes": st.map(|s| s.codes as u64).or_else(|| finished.as_ref().and_then(|f| f["f2_nodes"].as_u64())),
            "demos_served": st.map(|s| s.demos_served).or_else(|| finished.as_ref().and_then(|f| f["demos_served"].as_u64())),
            "demos_received": st.map(|s| s.demos_received).or_else(|| finished.as_ref().and_then(|f| f["demos_received"].as_u64())),
            "rejected_frames": st.map(|s| s.rejected_frames),
            "rejected_by": st.map(|s| crate::report::summary::rejected_json(&s.rejected_by)),
            "confidences": st.map(|s| json!(s.confidences)).or_else(|| finished.as_ref().map(|f| f["confidences"].clone())),
            "prediction_accuracy": st.map(|s| crate::report::accuracy::pct(s.moves_hit, s.moves_checked))
                .unwrap_or_else(|| finished.as_ref().and_then(|f| crate::report::accuracy::pct(f["moves_hit"].as_u64()?, f["moves_checked"].as_u64()?))),
            "cpu_ticks": stats.map(|s| s.cpu_ticks),
            "rss_kib": stats.map(|s| s.rss_kib),
            "peak_rss_kib": stats.map(|s| s.peak_rss_kib),
        }));
    }
    Ok(out)
}

/// What a process is doing, from whether it is alive and the exit status the launcher
/// recorded (`processes.json`): `running`, `exited 0`, `exited 1`, `interrupted` (exit 130:
/// SIGINT/SIGTERM, as the launcher stops a run), `killed (signal 9)`, or `gone` when it is
/// dead and no launcher saw it end (the launcher itself was killed).
pub fn state(alive: bool, exit: &Value) -> String {
    if alive {
        return "running".into();
    }
    let Some(e) = exit.as_str() else {
        return "gone".into();
    };
    if let Some(c) = e.strip_prefix("exit code ") {
        return if c == "130" {
            "interrupted".into()
        } else {
            format!("exited {c}")
        };
    }
    if let Some(sig) = e.strip_prefix("signal ") {
        return format!("killed (signal {sig})");
    }
    e.to_string()
}

/// The run-level lines `ps` prints above its table: restarts, and what stopped the run.
pub fn run_lines(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let procs = crate::files::read_json(&dir.join("processes.json"));
    if let Some(r) = procs.as_ref().and_then(|p| p["restarts"].as_u64()) {
        if r > 0 {
            out.push(format!("restarts: {r}"));
        }
    }
    if let Some(s) = crate::files::read_json(&dir.join("summary.json")) {
        match s["stopped_by"].as_str() {
            Some(why) => out.push(format!("stopped: {why}")),
            None if s["complete"] == true => out.push("finished".into()),
            None => {}
        }
    }
    out
}

/// One column of a process table: header, width, and how a row shows in it.
#[derive(Clone, Copy)]
pub struct Column {
    pub header: &'static str,
    pub width: usize,
    pub left: bool,
    pub cell: fn(&Value) -> String,
}

/// A JSON value as a table cell: `-` for null, strings unquoted.
pub fn plain(v: &Value) -> String {
    match v {
        Value::Null => "-".to_string(),
        Value::String(x) => x.clone(),
        x => x.to_string(),
    }
}

/// A column (usable in constants).
pub const fn col(
    header: &'static str,
    width: usize,
    left: bool,
    cell: fn(&Value) -> String,
) -> Column {
    Column {
        header,
        width,
        left,
        cell,
    }
}

/// The columns of `memas ps`.
pub const PS_COLUMNS: &[Column] = &[
    col("NAME", 12, true, |r| plain(&r["name"])),
    col("PID", 7, false, |r| plain(&r["pid"])),
    col("ROLE", 9, true, |r| plain(&r["role"])),
    col("ID", 3, false, |r| plain(&r["id"])),
    col("STATE", 17, true, |r| plain(&r["state"])),
    col("MISSION", 8, false, |r| plain(&r["mission"])),
    col("STEP", 5, false, |r| plain(&r["step"])),
    col("SUCCESS", 8, false, success),
    col("F2", 6, false, |r| plain(&r["f2_nodes"])),
    col("SERVED", 7, false, |r| plain(&r["demos_served"])),
    col("GOT", 7, false, |r| plain(&r["demos_received"])),
    col("PRED%", 6, false, accuracy),
];

/// The exact-move prediction accuracy so far, in percent (`-` without prediction).
pub fn accuracy(r: &Value) -> String {
    r["prediction_accuracy"]
        .as_f64()
        .map_or("-".into(), |v| format!("{v:.1}%"))
}

/// The success rate over the last 100 missions, in percent.
pub fn success(r: &Value) -> String {
    if r["role"] == "predator" {
        return "-".into();
    }
    r["success_rate"]
        .as_f64()
        .map_or("-".into(), |v| format!("{:.1}%", 100.0 * v))
}

/// `rows` as a table with `columns` — and, in a run over hosts, a HOST column after the first
/// — one line per row after the header line.
pub fn table(rows: &[Value], columns: &[Column]) -> String {
    let mut columns = columns.to_vec();
    if rows.iter().any(|r| r["host"].is_string()) {
        columns.insert(
            1.min(columns.len()),
            col("HOST", 6, true, |r| plain(&r["host"])),
        );
    }
    let columns = &columns[..];
    let line = |cells: Vec<String>| {
        let mut l = String::new();
        for (c, v) in columns.iter().zip(cells) {
            if !l.is_empty() {
                l.push(' ');
            }
            if c.left {
                l.push_str(&format!("{v:<w$}", w = c.width));
            } else {
                l.push_str(&format!("{v:>w$}", w = c.width));
            }
        }
        l.trim_end().to_string() + "\n"
    };
    let mut out = line(columns.iter().map(|c| c.header.to_string()).collect());
    for r in rows {
        out.push_str(&line(columns.iter().map(|c| (c.cell)(r)).collect()));
    }
    out
}

/// Print the run's lines and the rows as a table.
pub fn print(dir: &Path, rows: &[Value]) {
    for l in run_lines(dir) {
        println!("{l}");
    }
    print!("{}", table(rows, PS_COLUMNS));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_state_says_how_it_ended() {
        assert_eq!(state(true, &Value::Null), "running");
        assert_eq!(state(false, &json!("exit code 0")), "exited 0");
        assert_eq!(state(false, &json!("exit code 1")), "exited 1");
        assert_eq!(state(false, &json!("exit code 130")), "interrupted");
        assert_eq!(state(false, &json!("signal 9")), "killed (signal 9)");
        assert_eq!(state(false, &Value::Null), "gone");
    }
}
