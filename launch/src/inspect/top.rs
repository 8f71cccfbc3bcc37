//! `memas top RUN_DIR`: a live view of a launch, refreshed every second — one row per process
//! with its CPU share and memory from /proc and its mission, step, success rate, F2 nodes,
//! demonstrations and model confidences from its status service (the rows of `memas ps`).

use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use crate::inspect::ps::{self, col, plain as text, Column};
use crate::Failure;

/// The columns of `memas top`: `memas ps`'s, with CPU, memory and confidences.
pub const TOP_COLUMNS: &[Column] = &[
    col("NAME", 12, true, |r| text(&r["name"])),
    col("PID", 7, false, |r| text(&r["pid"])),
    col("STATE", 8, true, |r| short_state(&text(&r["state"]))),
    col("CPU%", 5, false, |r| {
        r["cpu_pct"]
            .as_f64()
            .map_or("-".into(), |v| format!("{v:.0}"))
    }),
    col("RSS", 7, false, |r| {
        r["rss_kib"]
            .as_u64()
            .map_or("-".into(), |k| format!("{:.1}M", k as f64 / 1024.0))
    }),
    col("MISSION", 7, false, |r| text(&r["mission"])),
    col("STEP", 4, false, |r| text(&r["step"])),
    col("SUCCESS", 7, false, ps::success),
    col("F2", 5, false, |r| text(&r["f2_nodes"])),
    col("SERVED", 6, false, |r| text(&r["demos_served"])),
    col("GOT", 6, false, |r| text(&r["demos_received"])),
    col("REJ", 4, false, |r| text(&r["rejected_frames"])),
    col("PRED%", 6, false, ps::accuracy),
    col("CONFIDENCES", 11, true, |r| {
        match r["confidences"].as_array() {
            Some(v) if !v.is_empty() => v.iter().map(text).collect::<Vec<_>>().join(" "),
            _ => "-".into(),
        }
    }),
];

/// `memas ps`'s state in at most 8 characters, for `top`'s narrow column: `running`,
/// `stopped` (interrupted: the launcher stopped it), `exit N`, `sig N` (killed), `gone`.
fn short_state(s: &str) -> String {
    if s == "interrupted" {
        return "stopped".into();
    }
    if let Some(c) = s.strip_prefix("exited ") {
        return format!("exit {c}");
    }
    if let Some(sig) = s
        .strip_prefix("killed (signal ")
        .and_then(|x| x.strip_suffix(')'))
    {
        return format!("sig {sig}");
    }
    // (a status no other line names: "unknown status")
    if s.len() > 8 {
        return "?".into();
    }
    s.to_string()
}

/// Refresh every `every` until the run's processes are all gone, Ctrl-C, `q` (on a terminal)
/// or `frames` refreshes. On a terminal the screen is redrawn; otherwise the frames follow
/// each other.
pub fn top(dir: &Path, every: Duration, frames: Option<u64>) -> Result<(), Failure> {
    let missions = crate::scenario::load_run_scenario(dir)
        .ok()
        .map(|s| s.missions);
    let tty = std::io::stdout().is_terminal();
    // `q` quits on a terminal (the terminal's mode is put back when `keys` drops)
    let keys = tty.then(memas_bus::terminal::Keys::new).flatten();
    let ticks = memas_bus::process::clock_ticks_per_second() as f64;
    let interrupted = crate::signals::interrupted();
    let mut last: HashMap<String, (u64, Instant)> = HashMap::new();
    let mut shown = 0u64;
    loop {
        let t0 = Instant::now();
        let mut rows = ps::rows(dir)?;
        for r in rows.iter_mut() {
            let name = r["name"].as_str().unwrap_or("?").to_string();
            if let Some(now) = r["cpu_ticks"].as_u64() {
                if let Some((before, at)) = last.get(&name) {
                    let dt = at.elapsed().as_secs_f64().max(1e-3);
                    let pct = 100.0 * now.saturating_sub(*before) as f64 / ticks / dt;
                    r["cpu_pct"] = pct.into();
                }
                last.insert(name, (now, Instant::now()));
            }
        }
        let alive = rows.iter().filter(|r| r["state"] == "running").count();
        let world_mission = rows
            .iter()
            .find(|r| r["role"] == "world")
            .and_then(|r| r["mission"].as_u64());
        let mut screen = String::new();
        if tty {
            screen.push_str("\x1b[H\x1b[2J");
        }
        screen.push_str(&format!(
            "memas top  {}  {}  mission {}{}  {} of {} processes running{}{}\n\n",
            dir.display(),
            crate::files::utc_stamp(),
            world_mission.map_or("-".into(), |m| m.to_string()),
            missions.map_or(String::new(), |m| format!(" / {m}")),
            alive,
            rows.len(),
            ps::run_lines(dir)
                .iter()
                .map(|l| format!("  {l}"))
                .collect::<String>(),
            if keys.is_some() { "  (q quits)" } else { "" },
        ));
        screen.push_str(&ps::table(&rows, TOP_COLUMNS));
        if !tty {
            screen.push('\n');
        }
        let mut o = std::io::stdout().lock();
        let _ = o.write_all(screen.as_bytes());
        let _ = o.flush();
        drop(o);
        shown += 1;
        if alive == 0 {
            println!("every process of the run has exited");
            return Ok(());
        }
        if frames.is_some_and(|f| shown >= f) || interrupted.load(Ordering::Relaxed) {
            return Ok(());
        }
        let rest = every.saturating_sub(t0.elapsed());
        let until = Instant::now() + rest;
        while Instant::now() < until && !interrupted.load(Ordering::Relaxed) {
            match &keys {
                Some(k) => {
                    if matches!(k.key(Duration::from_millis(50)), Some(b'q' | b'Q')) {
                        println!();
                        return Ok(());
                    }
                }
                None => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every state `memas ps` names fits `top`'s STATE column.
    #[test]
    fn every_state_fits_its_column() {
        let width = TOP_COLUMNS
            .iter()
            .find(|c| c.header == "STATE")
            .unwrap()
            .width;
        let exit = |e: &str| serde_json::Value::String(e.into());
        let states = [
            ps::state(true, &serde_json::Value::Null),
            ps::state(false, &serde_json::Value::Null),
            ps::state(false, &exit("exit code 130")),
            ps::state(false, &exit("exit code 255")),
            ps::state(false, &exit("signal 15")),
            ps::state(false, &exit("unknown status")),
        ];
        for s in &states {
            let short = short_state(s);
            assert!(short.len() <= width, "{s:?} as {short:?}");
        }
        assert_eq!(short_state(&states[4]), "sig 15");
        assert_eq!(short_state(&states[2]), "stopped");
    }
}
