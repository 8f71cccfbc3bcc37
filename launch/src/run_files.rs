//! A run's iceoryx2 files: its own config (a prefix of its own, what `iox2` reads from the
//! run folder), making the node-id counter owner-only, and removing the files of runs that no
//! live process is left to remove.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::output::write_atomic;
use crate::Failure;

/// Files of a run whose name starts with the run's iceoryx2 prefix, below `/dev/shm` and the
/// iceoryx2 root path; removed once no process of the run is alive.
pub fn stale_files(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with(prefix) {
                out.push(p);
            } else if p.is_dir() && !p.is_symlink() {
                stack.push(p);
            }
        }
    }
    out
}

/// Remove the iceoryx2 files of earlier runs that have no live process left (a launcher that
/// was killed could not clean up). A run with any live node is left alone, and so is a run
/// whose newest file is younger than [`STALE_AFTER`] (it may be starting up). Returns the run
/// ids cleaned and the number of files removed.
pub const STALE_AFTER: Duration = Duration::from_secs(3);

pub fn clean_dead_runs(own: &str) -> (Vec<String>, usize) {
    let mut runs: std::collections::BTreeSet<String> = Default::default();
    for f in stale_files("iox2_") {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        // iox2_<12 hex>_…: the prefix of a memas run
        let Some(rest) = name.strip_prefix("iox2_") else {
            continue;
        };
        let run: String = rest.chars().take_while(|c| *c != '_').collect();
        if run.len() == 12 && run.chars().all(|c| c.is_ascii_hexdigit()) && run != own {
            runs.insert(run);
        }
    }
    let Ok(template) = broker_config() else {
        return (Vec::new(), 0);
    };
    let mut cleaned = Vec::new();
    let mut files = 0;
    for run in runs {
        let Ok(cfg) = memas_bus::ipc::load_config(&template, &run) else {
            continue;
        };
        let nodes = memas_bus::ipc::list_nodes(&cfg, false).unwrap_or_default();
        if nodes.iter().any(|n| n.alive) {
            continue;
        }
        let prefix = memas_bus::ipc::prefix_of(&run);
        let found = stale_files(&prefix);
        let young = found.iter().any(|f| {
            std::fs::metadata(f)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_none_or(|age| age < STALE_AFTER)
        });
        if young {
            continue;
        }
        files += found.len();
        let _ = memas_bus::ipc::list_nodes(&cfg, true);
        remove_stale(&prefix);
        cleaned.push(run);
    }
    (cleaned, files)
}

pub fn remove_stale(prefix: &str) -> usize {
    let files = stale_files(prefix);
    for f in &files {
        if f.is_dir() {
            let _ = std::fs::remove_dir_all(f);
        } else {
            let _ = std::fs::remove_file(f);
        }
    }
    files.len()
}

/// Write `<dir>/config/iceoryx2.toml`: the template with the run's prefix (what `iox2` reads
/// when started from the run folder). Returns the config and the file.
pub fn write_run_config(
    dir: &Path,
    run_id: &str,
) -> Result<(memas_bus::ipc::Config, PathBuf), Failure> {
    let cfg_dir = dir.join("config");
    std::fs::create_dir_all(&cfg_dir).map_err(|e| Failure::Io(e.to_string()))?;
    let template = broker_config()?;
    let cfg = memas_bus::ipc::load_config(&template, run_id)
        .map_err(|e| Failure::Config(e.to_string()))?;
    let iox_path = cfg_dir.join("iceoryx2.toml");
    let text = memas_bus::ipc::config_toml(&cfg).map_err(|e| Failure::Io(e.to_string()))?;
    write_atomic(&iox_path, text.as_bytes()).map_err(|e| Failure::Io(e.to_string()))?;
    Ok((cfg, iox_path))
}

/// Make the run's iceoryx2 node-id counter (`<prefix>…global_mgmt` in /dev/shm) owner-only.
/// iceoryx2 0.10 creates it 0666, explicitly (a umask does not change it); every other file
/// of the run it makes 0600 or 0400. Returns how many files were found (0 until the world
/// has created it).
pub fn owner_only(prefix: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut found = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with(prefix) && name.ends_with("global_mgmt") {
            found += 1;
            let _ = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
    found
}

/// The iceoryx2 config template: `broker-config/iceoryx2.toml` of the source tree, or next to
/// the binaries, or `$MEMAS_BROKER_CONFIG`.
pub fn broker_config() -> Result<PathBuf, Failure> {
    if let Ok(p) = std::env::var("MEMAS_BROKER_CONFIG") {
        return Ok(PathBuf::from(p));
    }
    let mut candidates = vec![PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../broker-config/iceoryx2.toml"
    ))];
    if let Ok(b) = crate::spawn::bin_dir() {
        candidates.push(b.join("broker-config/iceoryx2.toml"));
    }
    candidates.push(PathBuf::from("broker-config/iceoryx2.toml"));
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        Failure::Config("broker-config/iceoryx2.toml not found (set MEMAS_BROKER_CONFIG)".into())
    })
}
