//! A run's iceoryx2 files: its own config (a prefix of its own, what `iox2` reads from the
//! run folder), making the node-id counter owner-only, and removing the files of runs that no
//! live process is left to remove.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::files::write_atomic;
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
    // each run, with the domains it has files of here (a machine of a run over hosts may hold
    // only one of its domains past the first: its nodes are listed in that domain)
    let mut runs: std::collections::BTreeMap<String, std::collections::BTreeSet<usize>> =
        Default::default();
    for f in stale_files("iox2_") {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        if let Some((run, domain)) = run_and_domain(&name) {
            if run != own {
                runs.entry(run).or_default().insert(domain);
            }
        }
    }
    let Ok(template) = broker_config() else {
        return (Vec::new(), 0);
    };
    let mut cleaned = Vec::new();
    let mut files = 0;
    for (run, mut domains) in runs {
        domains.insert(0);
        let cfgs: Vec<_> = domains
            .iter()
            .filter_map(|&d| memas_bus::ipc::load_domain_config(&template, &run, d).ok())
            .collect();
        let alive = cfgs.iter().any(|cfg| {
            memas_bus::ipc::list_nodes(cfg, false)
                .unwrap_or_default()
                .iter()
                .any(|n| n.alive)
        });
        if alive || cfgs.len() < domains.len() {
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
        for cfg in &cfgs {
            let _ = memas_bus::ipc::list_nodes(cfg, true);
        }
        remove_stale(&prefix);
        cleaned.push(run);
    }
    (cleaned, files)
}

/// The run (12 hex digits) and domain of an iceoryx2 file or folder name of a memas run:
/// `iox2_<run>_…` is domain 0's, `iox2_<run>_d<d>_…` and the folder `iox2_<run>_d<d>`
/// domain d's.
fn run_and_domain(name: &str) -> Option<(String, usize)> {
    let rest = name.strip_prefix("iox2_")?;
    let run: String = rest.chars().take_while(|c| *c != '_').collect();
    if run.len() != 12 || !run.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let after = rest[run.len()..].strip_prefix('_').unwrap_or("");
    let domain = after
        .strip_prefix('d')
        .map(|d| d.split('_').next().unwrap_or(""))
        .and_then(|d| d.parse::<usize>().ok())
        .filter(|&d| d > 0)
        .unwrap_or(0);
    Some((run, domain))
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
    if let Ok(b) = crate::files::bin_dir() {
        candidates.push(b.join("broker-config/iceoryx2.toml"));
    }
    candidates.push(PathBuf::from("broker-config/iceoryx2.toml"));
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        Failure::Config("broker-config/iceoryx2.toml not found (set MEMAS_BROKER_CONFIG)".into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_names_its_run_and_domain() {
        let r = |n: &str| run_and_domain(n);
        let run = "0123456789ab".to_string();
        assert_eq!(r("iox2_0123456789ab_abc.service"), Some((run.clone(), 0)));
        assert_eq!(r("iox2_0123456789ab_d2_x"), Some((run.clone(), 2)));
        assert_eq!(r("iox2_0123456789ab_d1"), Some((run.clone(), 1)));
        assert_eq!(r("iox2_0123456789ab_dx_y"), Some((run, 0)));
        assert_eq!(r("iox2_short_x"), None);
    }
}
