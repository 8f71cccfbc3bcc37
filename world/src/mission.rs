//! One mission (trial): initialisation (spec §3.4), the two-phase step (navigators, then
//! predators; DESIGN.md "Process model"), rewards, terminal outcomes and timeouts (§3.3, §3.6).

use rand::Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geom::{Action, ActionSet, Cell, Heading};
use crate::snapshot::{Body, Field, Outcome, Role, Snapshot, StateLayout};

/// Delayed (terminal-only) or immediate (1/(1+d) per step) navigator reward (spec §3.3, §10 #3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RewardMode {
    #[default]
    Delayed,
    Immediate,
}

/// The task: field, population, sensors and reward scheme.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskConfig {
    pub width: i32,
    pub height: i32,
    pub mines: usize,
    pub max_steps: u32,
    pub navigators: usize,
    pub predators: usize,
    pub layout: StateLayout,
    pub reward: RewardMode,
}

/// A configuration value that breaks a rule; `key` names it.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{key}: {message}")]
pub struct ConfigError {
    pub key: String,
    pub message: String,
}

impl ConfigError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl TaskConfig {
    /// The classic MNT (spec §3.1–3.5): `size`², `mines` mines, 30 steps, `agents` navigators,
    /// mine sonar + bearing (AV sonar when there are several agents and `av_sonar` is set).
    pub fn classic(size: i32, mines: usize, agents: usize, av_sonar: bool) -> Self {
        TaskConfig {
            width: size,
            height: size,
            mines,
            max_steps: 30,
            navigators: agents,
            predators: 0,
            layout: if av_sonar {
                StateLayout::classic_with_av()
            } else {
                StateLayout::classic()
            },
            reward: RewardMode::Delayed,
        }
    }

    /// The seed's adapted MNT (spec §3.6): 12 × 12, 6 mines, 30 steps, 38-entry state.
    pub fn adapted(navigators: usize, predators: usize) -> Self {
        TaskConfig {
            width: 12,
            height: 12,
            mines: 6,
            max_steps: 30,
            navigators,
            predators,
            layout: StateLayout::adapted(),
            reward: RewardMode::Delayed,
        }
    }

    pub fn agents(&self) -> usize {
        self.navigators + self.predators
    }

    /// Check every rule the mission relies on; the error names the offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.width < 2 || self.width > 4096 {
            return Err(ConfigError::new("field.width", "must be within 2..=4096"));
        }
        if self.height < 2 || self.height > 4096 {
            return Err(ConfigError::new("field.height", "must be within 2..=4096"));
        }
        if self.navigators == 0 {
            return Err(ConfigError::new(
                "navigators",
                "at least one navigator is needed",
            ));
        }
        if self.max_steps == 0 {
            return Err(ConfigError::new("max_steps", "must be at least 1"));
        }
        let cells = (self.width as usize) * (self.height as usize);
        // agents on distinct cells, a flag on a free cell, mines on the rest
        if self.agents() + 1 > cells {
            return Err(ConfigError::new(
                "navigators",
                format!(
                    "{} agents and a flag do not fit on {} cells",
                    self.agents(),
                    cells
                ),
            ));
        }
        if self.agents() + 1 + self.mines > cells {
            return Err(ConfigError::new(
                "field.mines",
                format!(
                    "{} mines do not fit beside {} agents and the flag on {} cells",
                    self.mines,
                    self.agents(),
                    cells
                ),
            ));
        }
        Ok(())
    }
}

/// How the learner should treat the transition that ended at this observation (spec §2,
/// "maxQ := 0 if hit a mine, 1 if reached the target").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Transition {
    /// An ordinary step (or a timeout): bootstrap from the new state.
    Continue,
    /// Terminal success: flag reached (navigator) or a capture (predator); maxQ = 1.
    Success,
    /// Terminal failure: mine, collision or capture; maxQ = 0.
    Failure,
}

/// What the world tells one agent at the start of its phase, or at the end of its mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    pub agent: usize,
    pub step: u32,
    /// `false` on the last observation of the agent's mission: it must not answer with an action.
    pub active: bool,
    /// Reward earned since the previous observation.
    pub reward: f64,
    pub transition: Transition,
    /// For navigators: how the mission ended, on the last observation.
    pub outcome: Option<Outcome>,
    /// The state vector (spec §1.1), after any dead-end turn.
    pub state: Vec<f64>,
    pub valid: ActionSet,
}

/// The two phases of a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    Navigators,
    Predators,
}

impl Phase {
    pub fn role(self) -> Role {
        match self {
            Phase::Navigators => Role::Navigator,
            Phase::Predators => Role::Predator,
        }
    }
}

/// An action the rules refuse.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RuleError {
    #[error("agent {agent} may not act now (wrong phase, ended, or unknown)")]
    NotActing { agent: usize },
    #[error("agent {agent}: action {action} leaves the field")]
    InvalidAction { agent: usize, action: usize },
}

/// One navigator's result for the metrics of spec §3.5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NavigatorResult {
    pub outcome: Outcome,
    pub steps: u32,
    pub start_distance: i32,
}

/// The missions every success rate is reported over (spec §3.5: per 100-mission block).
pub const BLOCK: usize = 100;

/// The percentage of each outcome (in [`Outcome::ALL`] order) over every navigator's result
/// of `missions` (one block, or any run of missions).
pub fn outcome_shares(missions: &[Vec<NavigatorResult>]) -> [f64; 5] {
    let mut counts = [0usize; 5];
    let mut all = 0;
    for r in missions.iter().flatten() {
        counts[Outcome::ALL
            .iter()
            .position(|o| *o == r.outcome)
            .expect("in ALL")] += 1;
        all += 1;
    }
    counts.map(|c| 100.0 * c as f64 / all.max(1) as f64)
}

/// One mission in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    cfg: TaskConfig,
    snap: Snapshot,
    step: u32,
    start_distance: Vec<i32>,
    steps_taken: Vec<u32>,
    reward: Vec<f64>,
    transition: Vec<Transition>,
    told_end: Vec<bool>,
    /// Action applied to each body in the current step (`None` = did not move).
    last_action: Vec<Option<Action>>,
    /// Agents that were active when the current phase began (their actions are expected).
    in_phase: Vec<bool>,
    over: bool,
}

impl Mission {
    /// Initialise a trial (spec §3.4): agents on distinct uniform cells (navigators first, then
    /// predators), the flag on a free cell, mines on cells with no agent, mine or flag; every
    /// heading is the adjusted target bearing. `cfg` must have passed [`TaskConfig::validate`].
    pub fn new(cfg: &TaskConfig, rng: &mut impl Rng) -> Mission {
        let (w, h) = (cfg.width, cfg.height);
        let cells = (w * h) as usize;
        let mut taken = vec![false; cells];
        fn pick(rng: &mut impl Rng, taken: &mut [bool], w: i32) -> Cell {
            loop {
                let k = rng.random_range(0..taken.len());
                if !taken[k] {
                    taken[k] = true;
                    return Cell::new(k as i32 % w, k as i32 / w);
                }
            }
        }
        let n = cfg.agents();
        let agent_cells: Vec<Cell> = (0..n).map(|_| pick(rng, &mut taken, w)).collect();
        let flag = pick(rng, &mut taken, w);
        let mut mines = vec![false; cells];
        for _ in 0..cfg.mines {
            let c = pick(rng, &mut taken, w);
            mines[(c.y * w + c.x) as usize] = true;
        }
        let field = Field {
            width: w,
            height: h,
            mines,
            flag,
        };
        let bodies: Vec<Body> = agent_cells
            .iter()
            .enumerate()
            .map(|(i, &c)| Body {
                role: if i < cfg.navigators {
                    Role::Navigator
                } else {
                    Role::Predator
                },
                cell: c,
                heading: Heading::N,
                ended: None,
            })
            .collect();
        let mut snap = Snapshot { field, bodies };
        for i in 0..n {
            let h = snap
                .target_of(i)
                .and_then(|t| Heading::bearing(snap.bodies[i].cell, t))
                .map_or(Heading::N, Heading::adjusted);
            snap.bodies[i].heading = h;
        }
        Mission::from_snapshot(cfg, snap)
    }

    /// A mission in a given physical state at step 0 (tests, replay, rendering). Start
    /// distances are measured from the bodies' cells.
    pub fn from_snapshot(cfg: &TaskConfig, snap: Snapshot) -> Mission {
        let n = snap.bodies.len();
        let start_distance = snap
            .bodies
            .iter()
            .map(|b| b.cell.chebyshev(snap.field.flag))
            .collect();
        Mission {
            cfg: cfg.clone(),
            snap,
            step: 0,
            start_distance,
            steps_taken: vec![0; n],
            reward: vec![0.0; n],
            transition: vec![Transition::Continue; n],
            told_end: vec![false; n],
            last_action: vec![None; n],
            in_phase: vec![false; n],
            over: false,
        }
    }

    pub fn config(&self) -> &TaskConfig {
        &self.cfg
    }

    pub fn snapshot(&self) -> &Snapshot {
        &self.snap
    }

    pub fn step(&self) -> u32 {
        self.step
    }

    pub fn is_over(&self) -> bool {
        self.over
    }

    fn acting(&self, i: usize) -> bool {
        !self.over && self.snap.bodies[i].is_active()
    }

    /// Start a phase: every active agent of the phase's role with no valid action turns 180°
    /// (spec §2, "dead end"). Returns the agents to observe now, in index order: the active
    /// ones, and those of the role whose end they have not been told yet.
    pub fn begin_phase(&mut self, phase: Phase) -> Vec<usize> {
        let role = phase.role();
        let mut out = Vec::new();
        for i in 0..self.snap.bodies.len() {
            self.in_phase[i] = false;
            if self.snap.bodies[i].role != role {
                continue;
            }
            if self.acting(i) {
                self.in_phase[i] = true;
                self.snap.bodies[i].heading = self.snap.phase_heading(i);
                out.push(i);
            } else if !self.told_end[i] {
                out.push(i);
            }
        }
        out
    }

    /// The agents that still have to be told that their mission ended, once it is over.
    pub fn closing_observers(&self) -> Vec<usize> {
        (0..self.snap.bodies.len())
            .filter(|&i| !self.acting(i) && !self.told_end[i])
            .collect()
    }

    /// Build agent `i`'s observation. The reward and transition it reports are consumed.
    pub fn observe(&mut self, i: usize) -> Observation {
        let active = self.acting(i);
        let b = &self.snap.bodies[i];
        let state = self.snap.sense(i, &self.cfg.layout);
        let valid = if active {
            self.snap.valid_actions(i)
        } else {
            ActionSet::EMPTY
        };
        let obs = Observation {
            agent: i,
            step: self.step,
            active,
            reward: self.reward[i],
            transition: self.transition[i],
            outcome: b.ended,
            state,
            valid,
        };
        self.reward[i] = 0.0;
        self.transition[i] = Transition::Continue;
        if !active {
            self.told_end[i] = true;
        }
        obs
    }

    fn active_at(&self, c: Cell, role: Role, except: usize) -> Option<usize> {
        self.snap
            .bodies
            .iter()
            .enumerate()
            .position(|(j, b)| j != except && b.role == role && b.is_active() && b.cell == c)
    }

    fn end(&mut self, i: usize, o: Outcome, t: Transition) {
        self.snap.bodies[i].ended = Some(o);
        self.transition[i] = t;
    }

    fn credit_capture(&mut self, p: usize) {
        self.reward[p] = 1.0;
        self.transition[p] = Transition::Success;
    }

    /// Apply the phase's moves in agent-index order (spec §3.6). Each navigator move is
    /// classified success → collision → capture → mine; a predator that moves onto an active
    /// navigator captures it. Agents that ended before their turn in this phase do not move.
    /// Errors list the refused actions; the others are applied.
    pub fn apply(&mut self, phase: Phase, actions: &[(usize, Action)]) -> Vec<RuleError> {
        let role = phase.role();
        let mut errors = Vec::new();
        let mut sorted: Vec<(usize, Action)> = actions.to_vec();
        sorted.sort_by_key(|(i, _)| *i);
        for (i, a) in sorted {
            if i >= self.snap.bodies.len() || self.snap.bodies[i].role != role || !self.in_phase[i]
            {
                errors.push(RuleError::NotActing { agent: i });
                continue;
            }
            if !self.acting(i) {
                continue; // ended earlier in this phase (collision, capture): the move is void
            }
            if !self.snap.valid_actions(i).contains(a) {
                errors.push(RuleError::InvalidAction {
                    agent: i,
                    action: a.index(),
                });
                continue;
            }
            let b = &self.snap.bodies[i];
            let (nc, nh) = a.apply(b.cell, b.heading);
            let b = &mut self.snap.bodies[i];
            b.cell = nc;
            b.heading = nh;
            self.steps_taken[i] += 1;
            self.last_action[i] = Some(a);
            match role {
                Role::Navigator => self.settle_navigator(i, nc),
                Role::Predator => {
                    if let Some(v) = self.active_at(nc, Role::Navigator, i) {
                        self.end(v, Outcome::Captured, Transition::Failure);
                        self.credit_capture(i);
                    }
                }
            }
        }
        errors
    }

    fn settle_navigator(&mut self, i: usize, nc: Cell) {
        if nc == self.snap.field.flag {
            self.reward[i] = 1.0;
            self.end(i, Outcome::Success, Transition::Success);
        } else if let Some(j) = self.active_at(nc, Role::Navigator, i) {
            self.end(i, Outcome::Collision, Transition::Failure);
            self.end(j, Outcome::Collision, Transition::Failure);
        } else if let Some(p) = self.active_at(nc, Role::Predator, i) {
            self.end(i, Outcome::Captured, Transition::Failure);
            self.credit_capture(p);
        } else if self.snap.field.is_mine(nc) {
            self.end(i, Outcome::Mine, Transition::Failure);
        } else if self.cfg.reward == RewardMode::Immediate {
            self.reward[i] = self.snap.proximity_reward(nc);
        }
    }

    /// Close the step: count it, time out the navigators still active after `max_steps`, and
    /// end the mission when no navigator is active.
    pub fn end_step(&mut self) {
        self.step += 1;
        if self.step >= self.cfg.max_steps {
            for i in 0..self.snap.bodies.len() {
                let b = &self.snap.bodies[i];
                if b.role == Role::Navigator && b.is_active() {
                    self.end(i, Outcome::Timeout, Transition::Continue);
                }
            }
            self.over = true;
        }
        if !self
            .snap
            .bodies
            .iter()
            .any(|b| b.role == Role::Navigator && b.is_active())
        {
            self.over = true;
        }
    }

    /// Actions applied in the step just closed, per body, and clear them for the next step.
    pub fn take_step_actions(&mut self) -> Vec<Option<Action>> {
        let out = self.last_action.clone();
        self.last_action.iter_mut().for_each(|a| *a = None);
        out
    }

    /// One whole step for an in-process driver: both phases, each with its decisions taken on
    /// the same snapshot (`decide` is called once per observation, in agent order, before any
    /// move of the phase is applied), then [`Mission::end_step`]. Returns the refused actions
    /// and the actions applied (for the digest).
    pub fn run_step(
        &mut self,
        mut decide: impl FnMut(Observation) -> Option<Action>,
    ) -> (Vec<RuleError>, Vec<Option<Action>>) {
        let mut errors = Vec::new();
        for phase in [Phase::Navigators, Phase::Predators] {
            let mut acts = Vec::new();
            for i in self.begin_phase(phase) {
                let obs = self.observe(i);
                if let Some(a) = decide(obs) {
                    acts.push((i, a));
                }
            }
            errors.extend(self.apply(phase, &acts));
        }
        self.end_step();
        (errors, self.take_step_actions())
    }

    /// Tell every agent not yet told that its mission is over (their last observation).
    pub fn close(&mut self, mut tell: impl FnMut(Observation)) {
        for i in self.closing_observers() {
            tell(self.observe(i));
        }
    }

    /// The navigators' results once the mission is over, in navigator order.
    pub fn navigator_results(&self) -> Vec<NavigatorResult> {
        self.snap
            .bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.role == Role::Navigator)
            .map(|(i, b)| NavigatorResult {
                outcome: b.ended.unwrap_or(Outcome::Timeout),
                steps: self.steps_taken[i],
                start_distance: self.start_distance[i],
            })
            .collect()
    }
}
