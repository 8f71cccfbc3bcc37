//! An agent's checkpoint (issue 7): what it writes at the start of every K-th mission, how it
//! goes on from one, and the files a predator leaves at shutdown.

use std::collections::BTreeMap;

use memas_bus::messages;
use memas_world::process::agent_label;

use super::{AgentNode, Brain};
use crate::external::Policy;
use crate::machine::Navigator;
use crate::predator::Predator;
use crate::prediction::PredictorState;
use crate::scenario::Social;
use crate::store;

/// How long an agent that was told the run ended waits for the last reports its end
/// checkpoint needs (they were all sent before the shutdown).
const END_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Sealed-file tag of an agent checkpoint, and its format version (5: the navigator's spec
/// holds `[navigator.ptl]`; 6: the online model's tree fallback, and
/// `navigator.prediction.queries`; a checkpoint of an earlier version is refused, never
/// misread).
pub const AGENT_CKPT_TAG: [u8; 4] = *b"ACKP";
pub const AGENT_CKPT_VERSION: u16 = 6;

/// An agent's checkpoint as written: its state at the start of mission `mission`, before the
/// mission's first observation (nothing of that mission in it; the world and the other
/// agents, restored at the same point, send it all again).
#[derive(serde::Serialize)]
struct CheckpointOut<'a> {
    mission: u64,
    index: usize,
    brain: BrainOut<'a>,
    at: Option<(u64, u32)>,
    next_corr: u64,
    rejected: &'a BTreeMap<String, u64>,
    reports: BTreeMap<u64, Vec<Option<messages::Report>>>,
    tuples: BTreeMap<(u64, u32), BTreeMap<u32, Vec<messages::Tuple>>>,
    /// An external policy's state (`Policy::checkpoint`), when it keeps one.
    policy: Option<Vec<u8>>,
}

#[derive(serde::Serialize)]
enum BrainOut<'a> {
    Navigator(&'a Navigator, Option<Box<PredictorState>>),
    Predator(&'a Predator),
}

/// [`CheckpointOut`] as read back (the same layout, owned).
#[derive(serde::Deserialize)]
struct CheckpointIn {
    mission: u64,
    index: usize,
    brain: BrainIn,
    at: Option<(u64, u32)>,
    next_corr: u64,
    rejected: BTreeMap<String, u64>,
    reports: BTreeMap<u64, Vec<Option<messages::Report>>>,
    tuples: BTreeMap<(u64, u32), BTreeMap<u32, Vec<messages::Tuple>>>,
    policy: Option<Vec<u8>>,
}

#[derive(serde::Deserialize)]
enum BrainIn {
    Navigator(Box<Navigator>, Option<Box<PredictorState>>),
    Predator(Predator),
}

/// The checkpoint `[evaluate]` names for navigator `index`: the one of the run's end at that
/// mission, else the run's checkpoint of that mission's start.
pub fn learnt_path(e: &crate::scenario::EvaluateSpec, index: usize) -> std::path::PathBuf {
    let (dir, label) = (std::path::Path::new(&e.from), format!("navigator-{index}"));
    let end = memas_bus::files::end_checkpoint_path(dir, &label, e.mission);
    if end.is_file() {
        end
    } else {
        memas_bus::files::checkpoint_path(dir, &label, e.mission)
    }
}

/// Navigator `index` as it was at the checkpoint `[evaluate]` names, with its behaviour
/// prediction's state if it predicted (`memas evaluate`).
pub(super) fn learnt_navigator(
    e: &crate::scenario::EvaluateSpec,
    index: usize,
) -> Result<(Navigator, Option<Box<PredictorState>>), String> {
    let path = learnt_path(e, index);
    let at = |m: String| format!("evaluate.from: {}: {m}", path.display());
    let bytes = std::fs::read(&path).map_err(|err| at(err.to_string()))?;
    let c: CheckpointIn = memas_bus::unseal(AGENT_CKPT_TAG, AGENT_CKPT_VERSION, &bytes)
        .map_err(|err| at(err.to_string()))?;
    match c.brain {
        BrainIn::Navigator(n, state) if c.index == index => Ok((*n, state)),
        _ => Err(at(format!("not navigator {index}'s checkpoint"))),
    }
}

impl AgentNode {
    /// Checkpoint into `dir` at the start of every `every`-th mission (0: never).
    pub fn with_checkpoints(mut self, dir: std::path::PathBuf, every: u64) -> Self {
        self.checkpoints = memas_bus::files::CheckpointPlan::new(dir, every);
        self
    }

    /// Go on from a checkpoint of this agent instead of mission 0. The candidate models are
    /// the ones [`AgentNode::new`] trained (a function of D and the seed); everything that
    /// changes during a run comes from the checkpoint.
    pub fn restore(mut self, bytes: &[u8]) -> Result<AgentNode, String> {
        let c: CheckpointIn = memas_bus::unseal(AGENT_CKPT_TAG, AGENT_CKPT_VERSION, bytes)
            .map_err(|e| e.to_string())?;
        if c.index != self.index {
            return Err(format!(
                "the checkpoint of agent {}, not of agent {}",
                c.index, self.index
            ));
        }
        let fresh = self.brain;
        let label = agent_label(self.navigators, self.index);
        let restore_policy = |p: &mut Option<Box<dyn Policy>>| -> Result<(), String> {
            let Some(p) = p.as_mut() else {
                return Ok(());
            };
            match &c.policy {
                Some(bytes) => p.restore(bytes).map_err(|e| format!("restore failed: {e}")),
                None => Err(format!(
                    "{label}'s policy keeps no state (it has no checkpoint() and restore()): it \
                     cannot go on from the checkpoint of mission {}; a restart or --resume \
                     needs both",
                    c.mission
                )),
            }
        };
        self.brain =
            match (fresh, c.brain) {
                (Brain::Navigator(fresh), BrainIn::Navigator(mut n, state)) => {
                    n.predictor = fresh.predictor;
                    n.policy = fresh.policy;
                    if fresh.td.is_frozen() {
                        // an evaluation's navigator, restarted or resumed: frozen still
                        n.td.freeze();
                    }
                    restore_policy(&mut n.policy)?;
                    match (n.predictor.as_mut(), state) {
                        (Some(p), Some(s)) => p.set_state(*s)?,
                        (None, None) => {}
                        _ => return Err(
                            "the checkpoint's behaviour prediction does not match the scenario's"
                                .into(),
                        ),
                    }
                    Brain::Navigator(n)
                }
                (Brain::Predator(fresh), BrainIn::Predator(mut p)) => {
                    p.policy = fresh.policy;
                    restore_policy(&mut p.policy)?;
                    Brain::Predator(p)
                }
                _ => return Err("a checkpoint of the other role".into()),
            };
        self.at = c.at;
        self.next_corr = c.next_corr;
        self.admission.rejected = c.rejected.into();
        self.coord.reports = c.reports;
        self.coord.tuples = c.tuples;
        self.restored_at = Some(c.mission);
        Ok(self)
    }

    /// Write the checkpoint of mission `m` (about to start) when one is due.
    pub(super) fn checkpoint(&mut self, m: u64) {
        if let Some(plan) = self
            .checkpoints
            .clone()
            .filter(|p| p.due(m, self.restored_at))
        {
            self.write_checkpoint(&plan, m);
        }
    }

    /// The run ended after mission `m`: a navigator of ours writes what it learnt, once it
    /// holds what a checkpoint of mission `m`'s start would
    /// ([`AgentNode::end_checkpoint_when_ready`]).
    pub(super) fn end_due(&mut self, m: u64) {
        let ours = matches!(&self.brain, Brain::Navigator(n) if n.policy.is_none());
        if ours && m > 0 && self.checkpoints.is_some() {
            self.end_due = Some((m, memas_bus::awake::AwakeInstant::now()));
            self.end_checkpoint_when_ready();
        }
    }

    /// The end checkpoint, once every navigator's report of the last mission is in (the
    /// brain's last inputs; PTL tuples wait in the coordinator, which `memas evaluate` does not
    /// read) — the frames come in any order, so before that the file would depend on timing:
    /// `<label>-end-<m>.ckpt` (`memas evaluate` reads it; no restart or resumption does). A
    /// failed write, or reports that never come (given [`END_WAIT`]), is logged, not fatal:
    /// the run is done, and `memas evaluate` says it takes an older checkpoint.
    pub(super) fn end_checkpoint_when_ready(&mut self) {
        let Some((m, since)) = self.end_due else {
            return;
        };
        let Brain::Navigator(n) = &self.brain else {
            return;
        };
        if !self.coord.ready(m, 0, n.social() == Social::Ptl, &[]) {
            if since.elapsed() > END_WAIT {
                self.end_due = None;
                tracing::warn!("mission {m}: no end checkpoint (the last reports never came)");
            }
            return;
        }
        self.end_due = None;
        let Some(plan) = self.checkpoints.clone() else {
            return;
        };
        let label = agent_label(self.navigators, self.index);
        let written = self.sealed_checkpoint(m).and_then(|b| {
            memas_bus::files::write_end_checkpoint(&plan.dir, &label, m, &b)
                .map_err(|e| e.to_string())
        });
        if let Err(e) = written {
            tracing::warn!("{}: no end checkpoint: {e}", plan.dir.display());
        }
    }

    fn write_checkpoint(&mut self, plan: &memas_bus::files::CheckpointPlan, m: u64) {
        let label = agent_label(self.navigators, self.index);
        let written = self
            .sealed_checkpoint(m)
            .and_then(|b| plan.write_sealed(&label, m, &b));
        if let Err(e) = written {
            self.fatal = Some(e);
        }
    }

    /// This agent's state at the start of mission `m`, sealed.
    fn sealed_checkpoint(&mut self, m: u64) -> Result<Vec<u8>, String> {
        let policy = match &mut self.brain {
            Brain::Navigator(n) => n.policy.as_mut(),
            Brain::Predator(p) => p.policy.as_mut(),
        }
        .map(|p| p.checkpoint());
        let policy = match policy {
            None | Some(Ok(None)) => None,
            Some(Ok(Some(bytes))) => Some(bytes),
            Some(Err(e)) => return Err(format!("mission {m}: checkpoint failed: {e}")),
        };
        let brain = match &self.brain {
            Brain::Navigator(n) => {
                BrainOut::Navigator(n, n.predictor.as_ref().map(|p| Box::new(p.state())))
            }
            Brain::Predator(p) => BrainOut::Predator(p),
        };
        let c = CheckpointOut {
            mission: m,
            index: self.index,
            brain,
            at: self.at,
            next_corr: self.next_corr,
            rejected: self.admission.rejected.as_map(),
            reports: self
                .coord
                .reports
                .iter()
                .filter(|(k, _)| **k < m)
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
            tuples: self
                .coord
                .tuples
                .iter()
                .filter(|(k, _)| **k < (m, 0))
                .map(|(k, v)| (*k, v.clone()))
                .collect(),
            policy,
        };
        memas_bus::seal(AGENT_CKPT_TAG, AGENT_CKPT_VERSION, &c)
            .map_err(|e| format!("checkpoint of mission {m}: {e}"))
    }

    /// At shutdown: a learning predator saves its checkpoint, a recording one its instances.
    pub(super) fn save_files(&mut self) -> Result<(), String> {
        let p = match &self.brain {
            Brain::Navigator(n) => return self.save_queries(n),
            Brain::Predator(p) => p,
        };
        let (ck_dir, rec_dir) = &self.predator_files;
        if let Some(ck) = p.checkpoint(self.seed) {
            store::save_predator(
                &store::predator_path(std::path::Path::new(ck_dir), p.id),
                &ck,
            )?;
        }
        if let Some(rec) = p.recorded() {
            let (mission, _) = self.at.unwrap_or((0, 0));
            store::save_opponent_data(
                &store::instances_path(std::path::Path::new(rec_dir), p.id),
                &store::OpponentData {
                    seed: self.seed,
                    missions: mission + 1,
                    instances: rec.to_vec(),
                    per_predator: vec![rec.len() as u64],
                },
            )?;
        }
        Ok(())
    }

    /// A navigator with a query log writes it into `navigator.prediction.queries`.
    fn save_queries(&self, n: &Navigator) -> Result<(), String> {
        match n.predictor.as_ref().and_then(|p| p.queries()) {
            Some(log) => store::save_queries(
                &store::queries_path(std::path::Path::new(&self.queries_dir), self.index),
                log,
            ),
            None => Ok(()),
        }
    }
}
