//! The world's checkpoints: its whole state at the start of a mission, sealed, and the run's
//! digest log beside them, appended at each checkpoint (issue 17: I/O linear in the run).

use std::collections::BTreeMap;

use memas_bus::messages;
use serde::{Deserialize, Serialize};

use super::{NavigatorResult, WorldNode};
use crate::digest::RunDigest;
use crate::rng::StreamRng;

/// Sealed-file tag of a world checkpoint.
pub const WORLD_CKPT_TAG: [u8; 4] = *b"WCKP";
/// Its format version.
pub const WORLD_CKPT_VERSION: u16 = 4;

/// The run's digest log in the checkpoint folder (the world's; `WorldCheckpoint::digest_len`).
pub const DIGEST_LOG: &str = "world-digest.log";

/// The world's whole state at the start of a mission (before the mission is drawn): what it
/// needs to go on from there as if it had never stopped (issue 7).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorldCheckpoint {
    pub mission_index: u64,
    rng: StreamRng,
    last_reports: Vec<Option<messages::Report>>,
    rounds_since: Vec<Vec<messages::Round>>,
    /// How much of the run's digest log (`world-digest.log` beside the checkpoints, appended
    /// at each checkpoint, so that checkpoints cost the missions since the last, not the whole
    /// run) this checkpoint covers, and its SHA-256.
    digest_len: u64,
    digest_hash: [u8; 32],
    digest_steps: u64,
    results: Vec<Vec<NavigatorResult>>,
    moves: Vec<Vec<(u64, u64)>>,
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
        self.digest_len = c.digest_len;
        let log = self.digest_log_prefix(c.digest_len, &c.digest_hash)?;
        self.digest = RunDigest::from_log(&log, c.digest_steps);
        self.results = c.results;
        self.moves = c.moves;
        self.admission.rejected = c.rejected.into();
        self.refused = c.refused;
        self.agent_steps = c.agent_steps;
        self.loop_before = c.loop_s;
        self.restored_at = Some(c.mission_index);
        Ok(self)
    }

    /// Write the checkpoint of the mission about to begin, when one is due.
    pub(super) fn checkpoint(&mut self) {
        let m = self.mission_index;
        let Some(plan) = self
            .checkpoints
            .clone()
            .filter(|p| p.due(m, self.restored_at))
        else {
            return;
        };
        // the digest log first, synced: a checkpoint never covers bytes not on disk
        if let Err(e) = self.append_digest_log(&plan.dir) {
            self.fatal = Some(e);
            return;
        }
        let c = WorldCheckpoint {
            mission_index: m,
            rng: self.rng.clone(),
            last_reports: self.last_reports.clone(),
            rounds_since: self.rounds_since.clone(),
            digest_len: self.digest_len,
            digest_hash: self.digest.prefix_hash(),
            digest_steps: self.digest.steps(),
            results: self.results.clone(),
            moves: self.moves.clone(),
            rejected: self.admission.rejected.as_map().clone(),
            refused: self.refused,
            agent_steps: self.agent_steps,
            loop_s: self.loop_s(),
        };
        if let Err(e) = plan.write("world", m, WORLD_CKPT_TAG, WORLD_CKPT_VERSION, &c) {
            self.fatal = Some(e);
        }
    }

    /// Append the digest's bytes since the last checkpoint to the run's digest log (the
    /// first checkpoint of a run not restored starts the file afresh), and sync it.
    fn append_digest_log(&mut self, dir: &std::path::Path) -> Result<(), String> {
        use std::io::Write;
        let path = dir.join(DIGEST_LOG);
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        std::fs::create_dir_all(dir).map_err(io)?;
        let new = self.digest.take_log();
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(self.digest_len > 0)
            .write(true)
            .truncate(self.digest_len == 0)
            .open(&path)
            .map_err(io)?;
        f.write_all(&new).map_err(io)?;
        f.sync_data().map_err(io)?;
        self.digest_len += new.len() as u64;
        Ok(())
    }

    /// The first `len` bytes of the run's digest log, which must hash to `hash`; the file is
    /// cut to them, so that the run appends where the checkpoint left it (a later checkpoint's
    /// bytes, of a run that crashed after it, go).
    fn digest_log_prefix(&self, len: u64, hash: &[u8; 32]) -> Result<Vec<u8>, String> {
        use sha2::Digest;
        let dir = &self.checkpoints.as_ref().ok_or("no checkpoint folder")?.dir;
        let path = dir.join(DIGEST_LOG);
        let io = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut log = std::fs::read(&path).map_err(io)?;
        if (log.len() as u64) < len {
            return Err(format!(
                "{}: {} bytes, the checkpoint needs {len}: not this run's digest log",
                path.display(),
                log.len()
            ));
        }
        log.truncate(len as usize);
        if <[u8; 32]>::from(sha2::Sha256::digest(&log)) != *hash {
            return Err(format!(
                "{}: its first {len} bytes are not the checkpoint's: not this run's digest log",
                path.display()
            ));
        }
        std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .and_then(|f| f.set_len(len))
            .map_err(io)?;
        Ok(log)
    }
}
