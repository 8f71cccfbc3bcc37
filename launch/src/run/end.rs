//! How a run ends, and what it says as it goes, whichever way it runs (processes,
//! [`crate::run::spawn`], or one, [`crate::run::in_process`]): the outcome, why it stopped
//! early, and the callback at every mission's end.

use memas_world::process::WorldResult;

use crate::report::progress::Progress;
use crate::Failure;

/// Outcome of a launch.
pub struct LaunchEnd {
    /// The world's result: of the whole run, or of the missions done when it stopped early
    /// (the world writes it when it is stopped, issue 13); `None` if it wrote none.
    pub result: Option<Box<WorldResult>>,
    /// Why the run stopped before its last mission, if it did.
    pub stop: Option<Stop>,
}

/// Why a launch stopped before its last mission.
#[derive(Debug, Clone)]
pub enum Stop {
    /// An agent died (exit 3): the message names it.
    AgentDied(String),
    /// Another failure (the world's own error: a missed deadline, …).
    Failed(String),
    /// Ctrl-C, SIGTERM or SIGHUP: every process was stopped.
    Interrupted,
}

impl Stop {
    /// What `summary.json` says in `stopped_by`.
    pub fn reason(&self) -> String {
        match self {
            Stop::AgentDied(m) | Stop::Failed(m) => m.clone(),
            Stop::Interrupted => {
                "interrupted (Ctrl-C, SIGTERM or SIGHUP): the run was stopped".into()
            }
        }
    }

    pub fn failure(&self) -> Failure {
        match self {
            Stop::AgentDied(m) => Failure::AgentDied(m.clone()),
            Stop::Failed(m) => Failure::Io(m.clone()),
            Stop::Interrupted => Failure::Interrupted(self.reason()),
        }
    }
}

impl LaunchEnd {
    /// The result of a run that went to its last mission; any early stop is the failure.
    pub fn finished(self) -> Result<WorldResult, Failure> {
        match (self.stop, self.result) {
            (None, Some(r)) => Ok(*r),
            (Some(s), _) => Err(s.failure()),
            (None, None) => Err(Failure::Io("the world wrote no result".into())),
        }
    }
}

/// Called at every mission end with the world's progress (missions done, recent success %,
/// at a block's end the block).
pub type OnMission = std::sync::Arc<dyn Fn(&memas_world::process::Progress) + Send + Sync>;

/// A mission callback that moves `p`'s bar and grows the run's `blocks.csv`.
pub fn bar_callback(
    p: &std::sync::Arc<Progress>,
    csv: crate::report::blocks::LiveCsv,
) -> OnMission {
    let h = p.clone();
    std::sync::Arc::new(move |pr| {
        h.set(
            pr.missions_done,
            &format!("success {:.1} %", pr.recent_success),
        );
        if let Some(v) = &pr.block {
            csv.append(pr.missions_done, v);
        }
    })
}
