//! The world's checkpoints: its whole state at the start of a mission, sealed, and beside them
//! the two logs of the run that each checkpoint extends by what happened since the last (the
//! digest's bytes, the missions' results), so that checkpointing costs I/O linear in the
//! run's length (issue 17).

use std::collections::BTreeMap;

use memas_bus::messages;
use serde::{Deserialize, Serialize};

use super::{NavigatorResult, WorldNode};
use crate::digest::RunDigest;
use crate::rng::StreamRng;

/// Sealed-file tag of a world checkpoint.
pub const WORLD_CKPT_TAG: [u8; 4] = *b"WCKP";
/// Its format version.
pub const WORLD_CKPT_VERSION: u16 = 6;

/// The run's digest log in the checkpoint folder: the bytes the run digest absorbed.
pub const DIGEST_LOG: &str = "world-digest.log";
/// The run's results log in the checkpoint folder: per mission, each navigator's result and
/// its checked and hit predictions, one sealed record of the missions of each checkpoint.
pub const RESULTS_LOG: &str = "world-results.log";
const RESULTS_TAG: [u8; 4] = *b"WRES";
const RESULTS_VERSION: u16 = 1;

/// The world's whole state at the start of a mission (before the mission is drawn): what it
/// needs to go on from there as if it had never stopped (issue 7).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorldCheckpoint {
    pub mission_index: u64,
    rng: StreamRng,
    last_reports: Vec<Option<messages::Report>>,
    rounds_since: Vec<Vec<messages::Round>>,
    /// The parts of the run's digest log and results log this checkpoint covers.
    digest_log: LogMark,
    digest_steps: u64,
    results_log: LogMark,
    rejected: BTreeMap<String, u64>,
    refused: u64,
    agent_steps: u64,
    /// Seconds of the step loop up to this checkpoint: a restart goes on counting from here,
    /// so `loop_s` and the rates of `agent_steps` over it are those of one run.
    loop_s: f64,
}

impl WorldNode {
    /// Checkpoint into `dir` at the start of every `every`-th mission (0: never).
    pub fn with_checkpoints(mut self, dir: std::path::PathBuf, every: u64) -> Self {
        self.checkpoints = memas_bus::files::CheckpointPlan::new(dir, every);
        if self.checkpoints.is_some() && !self.digest.keeps_log() && self.digest.steps() == 0 {
            self.digest = RunDigest::keeping_log();
        }
        self
    }

    /// Go on from a checkpoint (a sealed [`WorldCheckpoint`]) instead of mission 0.
    pub fn restore(mut self, bytes: &[u8]) -> Result<Self, String> {
        let c: WorldCheckpoint = memas_bus::unseal(WORLD_CKPT_TAG, WORLD_CKPT_VERSION, bytes)
            .map_err(|e| e.to_string())?;
        let n = self.n();
        if c.last_reports.len() != n
            || c.rounds_since.len() != self.sc.navigators
            || c.mission_index >= self.sc.missions
        {
            return Err(format!(
                "a checkpoint of another scenario ({} agents, mission {})",
                c.last_reports.len(),
                c.mission_index
            ));
        }
        self.mission_index = c.mission_index;
        self.rng = c.rng;
        self.last_reports = c.last_reports;
        self.rounds_since = c.rounds_since;
        let dir = self
            .checkpoints
            .as_ref()
            .ok_or("no checkpoint folder")?
            .dir
            .clone();
        let (log, bytes) = AppendLog::restore(DIGEST_LOG, &dir, c.digest_log)?;
        self.digest = RunDigest::from_log(&bytes, c.digest_steps);
        self.logs.digest = log;
        let (log, bytes) = AppendLog::restore(RESULTS_LOG, &dir, c.results_log)?;
        let missions: Vec<Vec<MissionRecord>> =
            memas_bus::unseal_each(RESULTS_TAG, RESULTS_VERSION, &bytes)
                .map_err(|e| format!("{}: {e}", dir.join(RESULTS_LOG).display()))?;
        (self.results, self.moves) = missions.into_iter().flatten().unzip();
        if self.results.len() as u64 != c.mission_index {
            return Err(format!(
                "{}: {} missions, the checkpoint is at mission {}: not this run's results log",
                dir.join(RESULTS_LOG).display(),
                self.results.len(),
                c.mission_index
            ));
        }
        self.logs.results = AppendLog {
            missions: self.results.len(),
            ..log
        };
        self.admission.rejected = c.rejected.into();
        self.refused = c.refused;
        self.agent_steps = c.agent_steps;
        self.loop_before = c.loop_s;
        self.restored_at = Some(c.mission_index);
        Ok(self)
    }

    /// Write the checkpoint of the mission about to begin, when one is due.
    pub(super) fn checkpoint(&mut self) {
        if self.fatal.is_some() {
            return; // a failed checkpoint ends the run: none after it may cover less
        }
        let m = self.mission_index;
        let Some(plan) = self
            .checkpoints
            .clone()
            .filter(|p| p.due(m, self.restored_at))
        else {
            return;
        };
        // the logs first, synced: a checkpoint never covers bytes not on disk
        let logged = self.logs.results.missions;
        let new: Vec<MissionRecord> = (self.results[logged..].iter().cloned())
            .zip(self.moves[logged..].iter().cloned())
            .collect();
        let appended = memas_bus::seal(RESULTS_TAG, RESULTS_VERSION, &new)
            .map_err(|e| format!("{RESULTS_LOG} at mission {m}: {e}"))
            .and_then(|b| self.logs.results.append(&plan.dir, &b, new.len()))
            .and_then(|()| {
                let bytes = self.digest.take_log();
                self.logs.digest.append(&plan.dir, &bytes, 0)
            });
        if let Err(e) = appended {
            self.fatal = Some(e);
            return;
        }
        let c = WorldCheckpoint {
            mission_index: m,
            rng: self.rng.clone(),
            last_reports: self.last_reports.clone(),
            rounds_since: self.rounds_since.clone(),
            digest_log: self.logs.digest.mark,
            digest_steps: self.digest.steps(),
            results_log: self.logs.results.mark,
            rejected: self.admission.rejected.as_map().clone(),
            refused: self.refused,
            agent_steps: self.agent_steps,
            loop_s: self.loop_s(),
        };
        if let Err(e) = plan.write("world", m, WORLD_CKPT_TAG, WORLD_CKPT_VERSION, &c) {
            self.fatal = Some(e);
        }
    }
}

/// One mission in the results log: each navigator's result, and its (checked, hit) predictions.
type MissionRecord = (Vec<NavigatorResult>, Vec<(u64, u64)>);

/// Which part of a log a checkpoint covers: its first `len` bytes, whose SHA-256 is `hash`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
struct LogMark {
    len: u64,
    hash: [u8; 32],
}

/// A file in the checkpoint folder that each checkpoint extends by what happened since the
/// last one, synced before the checkpoint that covers it; the first append of a run not
/// restored starts it afresh.
#[derive(Clone)]
pub(super) struct AppendLog {
    name: &'static str,
    mark: LogMark,
    hasher: sha2::Sha256,
    /// Missions in the file (the results log's; the digest log counts none).
    missions: usize,
}

/// The world's two logs.
#[derive(Clone)]
pub(super) struct Logs {
    digest: AppendLog,
    results: AppendLog,
}

impl Default for Logs {
    fn default() -> Logs {
        Logs {
            digest: AppendLog::new(DIGEST_LOG),
            results: AppendLog::new(RESULTS_LOG),
        }
    }
}

impl AppendLog {
    fn new(name: &'static str) -> AppendLog {
        use sha2::Digest;
        let hasher = sha2::Sha256::new();
        AppendLog {
            name,
            mark: LogMark {
                len: 0,
                hash: hasher.clone().finalize().into(),
            },
            hasher,
            missions: 0,
        }
    }

    /// Append `bytes` (holding `missions` missions) to the file in `dir`, and sync it.
    fn append(
        &mut self,
        dir: &std::path::Path,
        bytes: &[u8],
        missions: usize,
    ) -> Result<(), String> {
        use sha2::Digest;
        use std::io::Write;
        let path = dir.join(self.name);
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        std::fs::create_dir_all(dir).map_err(io)?;
        let fresh = self.mark.len == 0;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(!fresh)
            .write(true)
            .truncate(fresh)
            .open(&path)
            .map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_data().map_err(io)?;
        self.hasher.update(bytes);
        self.mark = LogMark {
            len: self.mark.len + bytes.len() as u64,
            hash: self.hasher.clone().finalize().into(),
        };
        self.missions += missions;
        Ok(())
    }

    /// The log `name` in `dir` as a checkpoint left it: its first `mark.len` bytes, which must
    /// hash to `mark.hash`; the file is cut to them, so that the run appends where the
    /// checkpoint left it (a later checkpoint's bytes, of a run that crashed after it, go).
    fn restore(
        name: &'static str,
        dir: &std::path::Path,
        mark: LogMark,
    ) -> Result<(AppendLog, Vec<u8>), String> {
        use sha2::Digest;
        let path = dir.join(name);
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut log = std::fs::read(&path).map_err(io)?;
        if (log.len() as u64) < mark.len {
            return Err(format!(
                "{}: {} bytes, the checkpoint needs {}: not this run's log",
                path.display(),
                log.len(),
                mark.len
            ));
        }
        log.truncate(mark.len as usize);
        let hasher = sha2::Sha256::new_with_prefix(&log);
        if <[u8; 32]>::from(hasher.clone().finalize()) != mark.hash {
            return Err(format!(
                "{}: its first {} bytes are not the checkpoint's: not this run's log",
                path.display(),
                mark.len
            ));
        }
        std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_len(mark.len))
            .map_err(io)?;
        Ok((
            AppendLog {
                name,
                mark,
                hasher,
                missions: 0,
            },
            log,
        ))
    }
}
