//! The run folder seen from outside (issue 13): `memas runs` lists run folders, `memas logs`
//! reads a run's process logs, `memas stop` stops the command that holds a folder.

use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::run::folder::{holder, LOCK};
use crate::Failure;

/// One row of `memas runs`.
fn describe(dir: &Path) -> Option<[String; 6]> {
    let s = crate::files::read_json(&dir.join("summary.json"));
    let has_run = s.is_some() || dir.join("config").exists() || dir.join(LOCK).exists();
    if !has_run {
        return None;
    }
    let held = holder(dir);
    let kind = match &s {
        Some(s) => match s["experiment"].as_str() {
            Some(e) => format!("experiment {e}"),
            None => s["command"].as_str().unwrap_or("?").to_string(),
        },
        None if dir.join("processes.json").exists() => "launch".into(),
        None => "?".into(),
    };
    let seed = s.as_ref().map_or("-".into(), |s| match &s["seeds"] {
        Value::Null => crate::inspect::ps::plain(&s["seed"]),
        Value::Array(a) if a.len() == 1 => crate::inspect::ps::plain(&a[0]),
        Value::Array(a) => format!("{} seeds", a.len()),
        n => format!("{n} seeds"),
    });
    let status = match (&held, &s) {
        (Some(pid), _) => format!("running (pid {pid})"),
        (None, Some(s)) if s["complete"] == false => "stopped".into(),
        (None, Some(_)) => "finished".into(),
        (None, None) => "stopped".into(),
    };
    let success = s
        .as_ref()
        .map_or("-".into(), |s| match s["final_success_rate"].as_f64() {
            Some(v) => format!("{v:.1}%"),
            None => "-".into(),
        });
    let digest = s.as_ref().map_or("-".into(), |s| {
        s["digest"]
            .as_str()
            .map_or("-".into(), |d| d.chars().take(12).collect())
    });
    Some([
        dir.display().to_string(),
        kind,
        seed,
        status,
        success,
        digest,
    ])
}

/// `memas runs [DIR]`: every run folder in DIR (default `runs`), and DIR itself if it is one.
pub fn runs(dir: &Path) -> Result<(), Failure> {
    let mut dirs: Vec<PathBuf> = vec![dir.to_path_buf()];
    let rd = std::fs::read_dir(dir)
        .map_err(|e| Failure::Config(format!("memas runs {}: {e}", dir.display())))?;
    let mut subs: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    subs.sort();
    dirs.extend(subs);
    let rows: Vec<[String; 6]> = dirs.iter().filter_map(|d| describe(d)).collect();
    let headers = ["FOLDER", "KIND", "SEED", "STATUS", "SUCCESS", "DIGEST"];
    let mut widths: Vec<usize> = headers.iter().map(|h| h.chars().count()).collect();
    for r in &rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut text = String::new();
    let mut line = |cells: &[String]| {
        let mut l = String::new();
        for (i, (c, w)) in cells.iter().zip(&widths).enumerate() {
            if i > 0 {
                l.push_str("  ");
            }
            l.push_str(&format!("{c:<w$}"));
        }
        text.push_str(l.trim_end());
        text.push('\n');
    };
    line(&headers.map(String::from));
    for r in &rows {
        line(r);
    }
    if rows.is_empty() {
        text.push_str(&format!("(no run folders in {})\n", dir.display()));
    }
    // a closed pipe (`memas runs | head`) is not an error
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
    Ok(())
}

/// The process logs of a launch folder, sorted (`world` first).
fn log_files(dir: &Path) -> Result<Vec<PathBuf>, Failure> {
    let logs = dir.join("logs");
    let rd = std::fs::read_dir(&logs).map_err(|e| {
        Failure::Config(format!(
            "memas logs {}: no process logs ({}: {e}); only `memas launch` writes them",
            dir.display(),
            logs.display()
        ))
    })?;
    let mut files: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "log"))
        .collect();
    files.sort_by_key(|p| (p.file_stem().is_none_or(|s| s != "world"), p.clone()));
    Ok(files)
}

/// `memas logs RUN_DIR [PROCESS] [--follow]`: every process's log (or PROCESS's, e.g.
/// `navigator-1`), each under a `==> name <==` line; `--follow` goes on printing what is
/// appended until the run ends (its folder's lock is released) or Ctrl-C.
pub fn logs(dir: &Path, process: Option<&str>, follow: bool) -> Result<(), Failure> {
    let mut files = log_files(dir)?;
    if let Some(p) = process {
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_stem().map(|s| s.to_string_lossy().to_string()))
            .collect();
        files.retain(|f| f.file_stem().is_some_and(|s| s == p));
        if files.is_empty() {
            return Err(Failure::Config(format!(
                "memas logs {}: no process {p:?}; the run's processes: {}",
                dir.display(),
                names.join(", ")
            )));
        }
    }
    let mut offsets = vec![0u64; files.len()];
    let interrupted = crate::signals::interrupted();
    let mut last_shown: Option<usize> = None;
    loop {
        for (i, f) in files.iter().enumerate() {
            let text = read_from(f, &mut offsets[i])?;
            if text.is_empty() {
                continue;
            }
            let mut o = std::io::stdout().lock();
            if files.len() > 1 && last_shown != Some(i) {
                let name = f.file_stem().unwrap_or_default().to_string_lossy();
                let _ = writeln!(o, "==> {name} <==");
            }
            let _ = o.write_all(text.as_bytes());
            let _ = o.flush();
            last_shown = Some(i);
        }
        if !follow
            || interrupted.load(std::sync::atomic::Ordering::Relaxed)
            || holder(dir).is_none()
        {
            // one last read after the run has ended, so its last lines are not lost
            if follow {
                for (i, f) in files.iter().enumerate() {
                    let text = read_from(f, &mut offsets[i])?;
                    let _ = std::io::stdout().lock().write_all(text.as_bytes());
                }
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The text of `f` from `*at` on (whole lines only), advancing `*at`.
fn read_from(f: &Path, at: &mut u64) -> Result<String, Failure> {
    let io = |e: std::io::Error| Failure::Io(format!("{}: {e}", f.display()));
    let mut file = std::fs::File::open(f).map_err(io)?;
    file.seek(std::io::SeekFrom::Start(*at)).map_err(io)?;
    let mut buf = Vec::new();
    file.read_to_end(&mut buf).map_err(io)?;
    let whole = buf.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    *at += whole as u64;
    Ok(String::from_utf8_lossy(&buf[..whole]).into_owned())
}

/// `memas stop RUN_DIR`: ask the command holding the folder to stop (SIGTERM: a launch stops
/// every process and writes what was done), and wait until it has.
pub fn stop(dir: &Path, wait: Duration) -> Result<(), Failure> {
    if !dir.is_dir() {
        return Err(Failure::Config(format!(
            "memas stop {}: no such folder",
            dir.display()
        )));
    }
    let Some(pid) = holder(dir) else {
        return Err(Failure::Config(format!(
            "memas stop {}: no command is running in this folder",
            dir.display()
        )));
    };
    memas_bus::process::terminate(pid);
    println!("sent SIGTERM to memas pid {pid}");
    let t0 = Instant::now();
    while holder(dir).is_some() {
        if t0.elapsed() > wait {
            return Err(Failure::Io(format!(
                "memas stop {}: pid {pid} still holds the folder after {} s",
                dir.display(),
                wait.as_secs()
            )));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    match crate::files::read_json(&dir.join("summary.json")) {
        Some(s) if s["complete"] == false => println!(
            "stopped after {} missions; {} (complete: false)",
            s["missions"],
            dir.join("summary.json").display()
        ),
        _ => println!("stopped"),
    }
    Ok(())
}
