//! The world's part of a scenario file (`launch/scenarios/*.toml`): seed, missions, the
//! population, the field and the runtime deadlines. Other sections of the file belong to the
//! agents and are ignored here; `memas` validates the whole file strictly.

use serde::{Deserialize, Serialize};

use crate::mission::{ConfigError, RewardMode, TaskConfig};
use crate::snapshot::StateLayout;

/// A key whose default changed after runs were stored, declared beside the key's own default
/// in its section (`CHANGED_DEFAULTS` of the section's type): a stored resolved scenario that
/// lacks the key ran with `was`, not with today's default, so reading it back must say so
/// (`memas_launch::scenario::parse_stored`). A new file that lacks it takes today's default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChangedDefault {
    /// The key's dotted path from the top of the file (`navigator.prediction.score`).
    pub key: &'static str,
    /// The value a stored scenario without the key ran with (an enum's name: a TOML string).
    pub was: &'static str,
}

/// `[field]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldSpec {
    pub size: i32,
    pub mines: usize,
    pub max_steps: u32,
    pub reward: RewardMode,
    /// The name of the world's random stream that lays out each mission (mines, flag, starts).
    /// A run's evaluation uses `missions`; the runs that make a predator set lay out theirs on
    /// streams of their own (`launch/src/experiments/predators.rs`), so the predators never meet the
    /// evaluation's missions before it.
    pub stream: String,
}

impl Default for FieldSpec {
    fn default() -> Self {
        FieldSpec {
            size: 12,
            mines: 6,
            max_steps: 30,
            reward: RewardMode::Delayed,
            stream: "missions".into(),
        }
    }
}

/// `[runtime]`: waits and cadences of the processes (never part of any result).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuntimeSpec {
    /// Longest wait for an expected message once the run has started.
    pub deadline_s: f64,
    /// Longest wait for every agent's hello at start.
    pub startup_s: f64,
    /// Record the wall time of every step (benchmarks; never changes a result).
    pub measure_steps: bool,
    /// A launch's processes checkpoint their whole state every this many missions (0: never);
    /// `on_agent_crash = "restart"` rolls back to the last complete set.
    pub checkpoint_every: u64,
    /// Each process publishes its status (for `memas ps` / `memas top`) about every this many
    /// milliseconds.
    pub status_ms: u64,
    /// Before blocking for the next frame, a process's loop spins this many microseconds
    /// watching its services (0: block at once). Trades CPU for wake-up latency; it pays
    /// only with a core to spare per process (docs/results/ipc.md).
    pub spin_us: u64,
    /// Frames that a later frame of their sender is sure to follow to their readers (PTL's
    /// tuple sets before the sender's action) go without a notification, so they wake no
    /// one (`memas_bus::Outbox::send_quiet`). Never changes a result. A launch over hosts
    /// turns it off: its bridges relay only the frames that wake them.
    pub quiet_frames: bool,
    /// Each process of a launch waits on a doorbell of its own, a futex word in the run's
    /// shared memory that every publisher to it rings, instead of an event service's
    /// listener per service it reads (`memas_bus::ipc::door`, docs/results/doorbell.md). Never
    /// changes a result. On by default; `false` is the WaitSet of before. A launch over
    /// hosts turns it off: its bridges wait on listeners.
    pub doorbell: bool,
    /// A run in one process (`memas run`, `--in-process`) drives every node from one thread,
    /// in turns (false), or gives each node a thread of its own (true). The same digest
    /// either way; in turns no message costs a thread switch (docs/results/ipc.md).
    pub in_process_threads: bool,
}

impl Default for RuntimeSpec {
    fn default() -> Self {
        RuntimeSpec {
            deadline_s: 10.0,
            startup_s: 60.0,
            measure_steps: false,
            checkpoint_every: 100,
            status_ms: 250,
            spin_us: 0,
            quiet_frames: true,
            doorbell: true,
            in_process_threads: false,
        }
    }
}

impl RuntimeSpec {
    /// The checks of the settings every process reads.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.deadline_s.is_nan() || self.deadline_s <= 0.0 {
            return Err(ConfigError::new("runtime.deadline_s", "must be positive"));
        }
        if !(10..=60_000).contains(&self.status_ms) {
            return Err(ConfigError::new(
                "runtime.status_ms",
                "must be between 10 and 60000",
            ));
        }
        if self.spin_us > 10_000 {
            return Err(ConfigError::new(
                "runtime.spin_us",
                "must be at most 10000 (10 ms)",
            ));
        }
        Ok(())
    }

    /// The loop timing of a process's transport.
    pub fn loop_timing(&self) -> memas_bus::LoopTiming {
        memas_bus::LoopTiming {
            status_every: std::time::Duration::from_millis(self.status_ms),
            spin: std::time::Duration::from_micros(self.spin_us),
            quiet: self.quiet_frames,
            doorbell: self.doorbell,
            ..Default::default()
        }
    }
}

/// What the world reads of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WorldScenario {
    #[serde(with = "memas_bus::seed")]
    pub seed: u64,
    pub missions: u64,
    pub navigators: usize,
    pub predators: usize,
    pub field: FieldSpec,
    pub runtime: RuntimeSpec,
    /// Missions per block of what a run reports: the success rate per block (the summary,
    /// `blocks.csv`, the plot, the final line). Changes no result (spec §3.5: 100).
    pub block: u64,
    /// Send the snapshot with each observation (behaviour prediction needs it) — to every
    /// navigator, and to the predators that are external commands ([`WorldScenario::external`]):
    /// ours never read it.
    pub snapshot_in_obs: bool,
    /// The scenario's external agents, as far as the world needs them.
    pub external: ExternalAgents,
}

/// Which agents' places external commands take (the scenario's `external`, docs/python.md):
/// the world sends them the snapshot their predictions may want.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExternalAgents {
    /// `predators[i]`: the command in predator i's place; empty keeps ours.
    pub predators: Vec<String>,
}

/// Whether `command`, in an agent's slot of the scenario's `external`, takes the slot: `""`
/// (or blanks) keeps ours. The launcher starts what it names; the world sends it the snapshot.
pub fn is_external_command(command: &str) -> bool {
    !command.trim().is_empty()
}

impl WorldScenario {
    /// Whether agent `i`'s observations carry the snapshot.
    pub fn snapshot_for(&self, i: usize) -> bool {
        self.snapshot_in_obs
            && (i < self.navigators
                || self
                    .external
                    .predators
                    .get(i - self.navigators)
                    .is_some_and(|c| is_external_command(c)))
    }
}

impl Default for WorldScenario {
    fn default() -> Self {
        WorldScenario {
            seed: 1,
            missions: 300,
            navigators: 3,
            predators: 3,
            field: FieldSpec::default(),
            runtime: RuntimeSpec::default(),
            block: crate::mission::BLOCK as u64,
            snapshot_in_obs: false,
            external: ExternalAgents::default(),
        }
    }
}

impl WorldScenario {
    /// The task: the adapted MNT state (38 entries) on `field.size`².
    pub fn task(&self) -> TaskConfig {
        TaskConfig {
            width: self.field.size,
            height: self.field.size,
            mines: self.field.mines,
            max_steps: self.field.max_steps,
            navigators: self.navigators,
            predators: self.predators,
            layout: StateLayout::adapted(),
            reward: self.field.reward,
        }
    }

    pub fn agents(&self) -> usize {
        self.navigators + self.predators
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.field.stream.is_empty() {
            return Err(ConfigError::new("field.stream", "must not be empty"));
        }
        if self.missions == 0 {
            return Err(ConfigError::new("missions", "must be at least 1"));
        }
        if self.block == 0 {
            return Err(ConfigError::new("block", "must be at least 1"));
        }
        self.runtime.validate()?;
        // an observation carries the rounds since the agent's last one: at most a mission's
        // steps, which admission bounds (a bound of the protocol, so checked here, not by the
        // rules in `mission`)
        if self.field.max_steps as usize + 2 > memas_bus::admit::MAX_ROUNDS {
            return Err(ConfigError::new(
                "max_steps",
                format!("at most {}", memas_bus::admit::MAX_ROUNDS - 2),
            ));
        }
        self.task().validate().map_err(|e| match e.key.as_str() {
            "field.width" | "field.height" => ConfigError::new("field.size", e.message),
            _ => e,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_steps_than_an_observation_may_carry_rounds_of_are_refused() {
        let mut sc = WorldScenario::default();
        assert!(sc.validate().is_ok());
        sc.field.max_steps = memas_bus::admit::MAX_ROUNDS as u32;
        assert_eq!(sc.validate().unwrap_err().key, "max_steps");
        sc.field.max_steps = memas_bus::admit::MAX_ROUNDS as u32 - 2;
        assert!(sc.validate().is_ok());
    }
}
