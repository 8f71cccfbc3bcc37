//! The world's account of a run: what it hands back when the run is over ([`WorldResult`],
//! from which `summary.json` is computed), its progress at each mission end for a launcher's
//! bar ([`Progress`]), and its status for `memas ps`/`top`.

use std::collections::BTreeMap;

use memas_bus::messages::{self, Kind};
use memas_bus::Topic;
use serde::{Deserialize, Serialize};

use super::{frame, percentiles, State, WorldNode};
use crate::mission::NavigatorResult;
use crate::snapshot::Outcome;

/// What the world hands back when the run is over (the summary is computed from it).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorldResult {
    pub run_id: u64,
    pub seed: u64,
    pub missions: u64,
    pub steps: u64,
    pub digest: String,
    /// Per mission, per navigator.
    pub results: Vec<Vec<NavigatorResult>>,
    /// Per mission, per navigator: the exact-move predictions checked in that mission and
    /// those that hit (from consecutive reports; empty for runs of earlier builds).
    #[serde(default)]
    pub moves: Vec<Vec<(u64, u64)>>,
    /// Each agent's last report.
    pub reports: Vec<Option<messages::Report>>,
    /// Pids from the hellos.
    pub pids: Vec<u32>,
    /// Frames dropped, per service and reason ("sim/agent/0/act: magic").
    pub rejected: BTreeMap<String, u64>,
    /// Actions the rules refused (should stay 0).
    pub refused_actions: u64,
    /// Agent actions applied (an agent-step is one agent's decision in one step).
    #[serde(default)]
    pub agent_steps: u64,
    /// Wall seconds from the first mission's start to the last one's end (start-up and
    /// shutdown excluded: the rate of the step loop is steps / loop_s).
    #[serde(default)]
    pub loop_s: f64,
    /// Peak resident memory of the process that ran the world (VmHWM), KiB.
    #[serde(default)]
    pub peak_rss_kib: u64,
    /// Step wall times in µs (p50, p90, p99, max, count) when `runtime.measure_steps` is on.
    pub step_us: Option<[f64; 5]>,
}

/// Progress at each mission end, for a launcher's progress bar.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub missions_done: u64,
    pub missions: u64,
    /// Success rate of the navigators over the last (up to) 100 missions, %.
    pub recent_success: f64,
    /// When this mission ended a block: the block's outcome shares (`outcome_shares`).
    pub block: Option<[f64; 5]>,
}

impl WorldNode {
    /// Seconds of the step loop: before the checkpoint restored from, and since.
    pub(super) fn loop_s(&self) -> f64 {
        self.loop_before
            + match self.loop_clock {
                (Some(a), Some(b)) => (b - a).as_secs_f64(),
                (Some(a), None) => a.elapsed().as_secs_f64(),
                _ => 0.0,
            }
    }

    /// The result once the run is over.
    pub fn result(&self) -> WorldResult {
        WorldResult {
            run_id: self.run_id,
            seed: self.sc.seed,
            missions: self.results.len() as u64,
            steps: self.digest.steps(),
            digest: self.digest.clone().finish_hex(),
            results: self.results.clone(),
            moves: self.moves.clone(),
            reports: self.last_reports.clone(),
            pids: self.hello.iter().map(|p| p.unwrap_or(0)).collect(),
            rejected: self.admission.rejected.as_map().clone(),
            refused_actions: self.refused,
            step_us: self.step_clock.as_ref().map(|(_, v)| percentiles(v)),
            agent_steps: self.agent_steps,
            loop_s: self.loop_s(),
            peak_rss_kib: memas_bus::process::own_peak_rss_kib(),
        }
    }

    /// A count summed over the agents' last reports (saturating: reports are untrusted).
    pub(super) fn sum_reports(&self, f: impl Fn(&messages::Report) -> u64) -> u64 {
        self.last_reports
            .iter()
            .flatten()
            .fold(0u64, |s, r| s.saturating_add(f(r)))
    }

    /// The navigators' success rate over the last (up to) 100 missions, in [0, 1].
    pub(super) fn recent_success(&self) -> f64 {
        let recent: Vec<&NavigatorResult> = self.results.iter().rev().take(100).flatten().collect();
        let ok = recent
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .count();
        ok as f64 / recent.len().max(1) as f64
    }

    /// Its status frame, for `memas ps`/`top`.
    pub(super) fn status_frame(&self) -> (Topic, Vec<u8>) {
        let st = messages::Status {
            role: "world".into(),
            id: 0,
            pid: std::process::id(),
            mission: self.mission_index,
            step: self.mission.as_ref().map_or(0, |m| m.step()),
            success_rate: self.recent_success(),
            codes: 0,
            demos_served: 0,
            demos_received: 0,
            rejected_frames: self.admission.rejected.total(),
            done: matches!(self.state, State::Draining | State::Done),
            rejected_by: self.admission.rejected.entries(),
            confidences: Vec::new(),
            moves_checked: self.sum_reports(|r| r.moves_checked),
            moves_hit: self.sum_reports(|r| r.moves_hit),
        };
        (
            Topic::WorldStatus,
            frame(self.header(Kind::Status, st.step), &st),
        )
    }
}
