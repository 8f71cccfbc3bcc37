//! Agents whose decisions come from outside MeMAS-P: a [`Policy`] (the Python package's
//! `memas.agent.run(policy)`) in a navigator's or a predator's place. The agent process, its
//! protocol, admission and deadlines stay ours; the policy is asked for an action, told a
//! mission's end, and — for a navigator under MeMAS — asked to teach or told a demonstration.
//!
//! **Architecture Invariant:** a policy's answer is never trusted: an action outside the
//! observation's valid set, or a policy that fails, ends the agent with an error naming the
//! mission and the step (it never reaches the world).

use memas_world::{Action, ActionSet, Observation, Role, Snapshot};

/// What a policy is told at a step (or at its mission's end, `obs.active` false).
#[derive(Debug, Clone, Copy)]
pub struct PolicyStep<'a> {
    pub role: Role,
    /// Index among its role.
    pub id: usize,
    pub mission: u64,
    pub obs: &'a Observation,
    /// The action this agent executed at its previous step of the mission (its own, or a
    /// teacher's demonstration); `None` at the first.
    pub executed: Option<Action>,
    /// The field of the observation, when the world sends it.
    pub snapshot: Option<&'a Snapshot>,
}

/// A decision maker outside MeMAS-P. Errors are the policy's own words (e.g. a Python
/// exception's last line); the agent ends with them.
pub trait Policy: Send + Sync {
    /// The action for an active observation (checked against `step.obs.valid` by the caller).
    fn act(&mut self, step: &PolicyStep) -> Result<u8, String>;
    /// The mission ended for this agent (`step.obs` is its last observation).
    fn end_mission(&mut self, step: &PolicyStep) -> Result<(), String>;
    /// Can it demonstrate (MeMAS teacher, AE advisor)? One that cannot is never asked.
    fn teaches(&self) -> bool;
    /// Does it take demonstrations? One that does not never asks for one.
    fn learns_from_demos(&self) -> bool;
    /// Its action for a student's state (checked against `valid` by the caller).
    fn demonstrate(&mut self, state: &[f64], valid: ActionSet) -> Result<u8, String>;
    /// A teacher's demonstration for `step` (the observation it asked on, which it was not
    /// asked to act on) arrived: it is the action executed at this step.
    fn on_demo(&mut self, action: Action, step: &PolicyStep) -> Result<(), String>;
    /// Its learning state for a checkpoint; `None` when it keeps none (then a restart of the
    /// agent is refused).
    fn checkpoint(&mut self) -> Result<Option<Vec<u8>>, String>;
    /// Go on from [`Policy::checkpoint`]'s bytes.
    fn restore(&mut self, bytes: &[u8]) -> Result<(), String>;
}

/// The action a policy answered, if it is one of `valid`; else the error saying so.
pub fn checked(answer: u8, valid: ActionSet, what: &str) -> Result<Action, String> {
    match Action::new(answer).filter(|a| valid.contains(*a)) {
        Some(a) => Ok(a),
        None => Err(format!(
            "{what} returned action {answer}, not one of the valid actions {:?}",
            valid.iter().map(Action::index).collect::<Vec<_>>()
        )),
    }
}

/// Ask `policy` about `step`: for an active observation its action, checked against the
/// valid set; for the last one of a mission, tell it (`None`). Errors name the mission and
/// step.
pub fn decide(policy: &mut dyn Policy, step: &PolicyStep) -> Result<Option<Action>, String> {
    let (mission, t) = (step.mission, step.obs.step);
    if !step.obs.active {
        return policy
            .end_mission(step)
            .map(|()| None)
            .map_err(|e| failed("end_mission", mission, t, e));
    }
    let a = policy.act(step).map_err(|e| failed("act", mission, t, e))?;
    checked(a, step.obs.valid, "act")
        .map(Some)
        .map_err(|e| at(mission, t, e))
}

/// A policy's error at (mission, step), for the agent's last words.
pub fn failed(what: &str, mission: u64, step: u32, e: String) -> String {
    format!("mission {mission}, step {step}: {what} failed: {e}")
}

/// Where a policy went wrong, before its words.
pub fn at(mission: u64, step: u32, e: String) -> String {
    format!("mission {mission}, step {step}: {e}")
}
