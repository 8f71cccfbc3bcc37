//! The scenario's external agents (`external.navigators`, `external.predators`): a command
//! of the user's in an agent's slot, which `memas launch` starts in place of our process
//! (`procs::Share::command`) — the Python package's `memas.agent.run(policy)` (docs/python.md).

use memas_world::scenario::is_external_command;
use serde::{Deserialize, Serialize};

use crate::Failure;

/// External agents: a command in a navigator's or a predator's slot, which `memas launch`
/// starts in place of our process with the same arguments (and `--role`) and the run key on
/// its standard input — the Python package's `memas.agent.run(policy)`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ExternalSpec {
    /// `navigators[i]`: the command in navigator i's place, split into words as a shell would
    /// (no shell runs it), e.g. `"python3 examples/random_agent.py"`; `""` keeps ours.
    pub navigators: Vec<String>,
    /// Likewise for the predators.
    pub predators: Vec<String>,
}

impl ExternalSpec {
    pub fn is_empty(&self) -> bool {
        self.navigators
            .iter()
            .chain(&self.predators)
            .all(|c| !is_external_command(c))
    }

    /// Per agent (navigators first), the words of its external command, if it has one.
    pub fn commands(&self, navigators: usize, predators: usize) -> Vec<Option<Vec<String>>> {
        let slot = |list: &[String], i: usize| {
            list.get(i)
                .filter(|c| is_external_command(c))
                .and_then(|c| shlex::split(c))
        };
        (0..navigators)
            .map(|i| slot(&self.navigators, i))
            .chain((0..predators).map(|i| slot(&self.predators, i)))
            .collect()
    }

    /// Every command splits into words, and names a slot that exists.
    pub(crate) fn validate(&self, navigators: usize, predators: usize) -> Result<(), Failure> {
        for (key, list, n) in [
            ("external.navigators", &self.navigators, navigators),
            ("external.predators", &self.predators, predators),
        ] {
            if list.len() > n {
                return Err(Failure::Config(format!(
                    "{key}: {} commands for {n} slots",
                    list.len()
                )));
            }
            for (i, c) in list.iter().enumerate() {
                if is_external_command(c) && shlex::split(c).is_none_or(|w| w.is_empty()) {
                    return Err(Failure::Config(format!(
                        "{key}[{i}]: {c:?} does not split into words (an unclosed quote?)"
                    )));
                }
            }
        }
        Ok(())
    }
}
