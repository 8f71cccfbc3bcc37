//! Atomic file writes, shared by every process (DESIGN.md invariant 6: nothing is
//! half-written).

use std::fs::{self, File};
use std::io::Write;
use std::path::Path;

/// Fault injection for the crash tests (docs/reliability.md): with
/// `MEMAS_FAILPOINT=write_atomic:NAME`, a process writing a file named NAME dies (abort)
/// halfway through the temp file, as if killed during the write.
fn failpoint(name: &std::ffi::OsStr) -> bool {
    std::env::var("MEMAS_FAILPOINT")
        .ok()
        .and_then(|v| v.strip_prefix("write_atomic:").map(str::to_string))
        .is_some_and(|n| name.to_str() == Some(n.as_str()))
}

/// Write `bytes` to `path` atomically: a temp file in the same folder, fsync, rename, fsync
/// the folder. A crash leaves either the old file or the new one, never a mix.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other(format!("{} has no file name", path.display())))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let written = (|| {
        let mut f = File::create(&tmp)?;
        if failpoint(name) {
            // a crash in the middle of the write: half the bytes reach the temp file
            f.write_all(&bytes[..bytes.len() / 2])?;
            f.sync_all()?;
            std::process::abort();
        }
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        // a failed write (a full disk) leaves the old file and no temp file beside it
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    File::open(dir)?.sync_all()?;
    Ok(())
}

/// The checkpoint of process `label` at the start of mission `mission` in `dir`
/// (`world-00000100.ckpt`, `navigator-2-00000100.ckpt`).
pub fn checkpoint_path(dir: &Path, label: &str, mission: u64) -> std::path::PathBuf {
    dir.join(format!("{label}-{mission:08}.ckpt"))
}

/// The checkpoint a process writes at a run's end (`<label>-end-<mission>.ckpt`,
/// `memas evaluate` reads a navigator's): a name [`checkpoint_missions`] does not read, so
/// no restart or resumption starts from it, and [`write_checkpoint`]'s keep rule leaves it.
pub fn end_checkpoint_path(dir: &Path, label: &str, mission: u64) -> std::path::PathBuf {
    dir.join(format!("{label}-end-{mission:08}.ckpt"))
}

/// Write a process's end checkpoint of mission `mission` atomically (the folder made if the
/// run had none yet: a run of no more missions than it checkpoints every has none); no other
/// checkpoint is removed.
pub fn write_end_checkpoint(
    dir: &Path,
    label: &str,
    mission: u64,
    bytes: &[u8],
) -> std::io::Result<()> {
    fs::create_dir_all(dir)?;
    write_atomic(&end_checkpoint_path(dir, label, mission), bytes)
}

/// The missions process `label` has an end checkpoint of in `dir`.
pub fn end_checkpoint_missions(dir: &Path, label: &str) -> std::collections::BTreeSet<u64> {
    checkpoint_missions(dir, &format!("{label}-end"))
}

/// Write a process's checkpoint of mission `mission` atomically and remove its checkpoints
/// older than `keep_from` (the set before the newest is kept: a crash between two processes'
/// writes leaves the older complete set to restart from).
pub fn write_checkpoint(
    dir: &Path,
    label: &str,
    mission: u64,
    keep_from: u64,
    bytes: &[u8],
) -> std::io::Result<()> {
    fs::create_dir_all(dir)?;
    write_atomic(&checkpoint_path(dir, label, mission), bytes)?;
    for m in checkpoint_missions(dir, label) {
        if m < keep_from {
            let _ = fs::remove_file(checkpoint_path(dir, label, m));
        }
    }
    Ok(())
}

/// The missions process `label` has a checkpoint of in `dir` (the inverse of
/// [`checkpoint_path`]); empty when there is no such folder.
pub fn checkpoint_missions(dir: &Path, label: &str) -> std::collections::BTreeSet<u64> {
    let prefix = format!("{label}-");
    fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            name.strip_prefix(&prefix)?
                .strip_suffix(".ckpt")?
                .parse::<u64>()
                .ok()
        })
        .collect()
}

/// Where and how often a process checkpoints: the schedule and the write both nodes share.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckpointPlan {
    pub dir: std::path::PathBuf,
    /// Every this many missions (> 0).
    pub every: u64,
}

impl CheckpointPlan {
    /// `None` for `every` = 0 (never).
    pub fn new(dir: std::path::PathBuf, every: u64) -> Option<CheckpointPlan> {
        (every > 0).then_some(CheckpointPlan { dir, every })
    }

    /// Is a checkpoint due at the start of mission `m`? Not at 0, and not again at the
    /// mission the process was restored from.
    pub fn due(&self, m: u64, restored_at: Option<u64>) -> bool {
        m > 0 && m.is_multiple_of(self.every) && restored_at != Some(m)
    }

    /// Write `sealed` (a checkpoint already sealed) as `label`'s of mission `m`, keeping the
    /// set before it.
    pub fn write_sealed(&self, label: &str, m: u64, sealed: &[u8]) -> Result<(), String> {
        write_checkpoint(&self.dir, label, m, m.saturating_sub(self.every), sealed)
            .map_err(|e| format!("checkpoint of mission {m}: {}: {e}", self.dir.display()))
    }

    /// Seal `state` (tag, version) and write it as `label`'s checkpoint of mission `m`,
    /// keeping the set before it.
    pub fn write<T: serde::Serialize>(
        &self,
        label: &str,
        m: u64,
        tag: [u8; 4],
        version: u16,
        state: &T,
    ) -> Result<(), String> {
        let b = crate::codec::seal(tag, version, state)
            .map_err(|e| format!("checkpoint of mission {m}: {e}"))?;
        self.write_sealed(label, m, &b)
    }
}
