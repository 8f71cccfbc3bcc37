//! What an agent says about itself: its report at the end of each mission (to the world and
//! the other navigators: fitness, codes, the demonstrations and prediction counters that
//! `summary.json` adds up) and its status (to `memas ps`/`top`).

use memas_bus::messages::{self, Kind};
use memas_bus::{Outbox, Topic};
use memas_world::process::frame;

use super::{AgentNode, Brain};
use crate::prediction::Predictor;

/// The exact-move accuracy fields of a navigator's report.
fn accuracy_report(p: &Predictor) -> messages::Report {
    let c = &p.counters;
    messages::Report {
        moves_checked: p.moves().0,
        moves_hit: p.moves().1,
        model_moves_checked: p.model_moves().iter().map(|m| m.0).collect(),
        model_moves_hit: p.model_moves().iter().map(|m| m.1).collect(),
        confusion: c.confusion.iter().flatten().copied().collect(),
        observed_moves: c.observed_moves,
        skipped_moves: c.skipped_moves,
        online_checked: c.online_checked,
        online_hits: c.online_hits,
        online_part_checked: c.online_parts.iter().map(|x| x.0).collect(),
        online_part_hit: c.online_parts.iter().map(|x| x.1).collect(),
        taught_moves: c.taught_moves,
        taught_refused: c.taught_refused,
        online_resets: p.online().map_or(0, |o| o.counters.resets),
        ..messages::Report::default()
    }
}

impl AgentNode {
    pub(super) fn report(&self, mission: u64, out: &mut Outbox) {
        let peak_rss_kib = memas_bus::process::own_peak_rss_kib();
        let body = match &self.brain {
            Brain::Navigator(n) => messages::Report {
                fitness: n.fitness(),
                codes: n.codes() as u32,
                demos_requested: n.counters.demos_requested,
                demos_received: n.counters.demos_received,
                demos_served: n.counters.demos_served,
                rejected_frames: self.rejected_total(),
                rejected_by: self.rejected_list(),
                eps_action: n.td.eps_action(),
                cq: n.ae.cq,
                aq: n.ae.aq,
                bq: n.ae.bq,
                tuples_merged: n.counters.tuples_merged,
                teaches: n.teaches(),
                predictions: n.predictor.as_ref().map_or(0, |p| p.counters.predictions),
                prediction_s: n
                    .predictor
                    .as_ref()
                    .map_or(0.0, |p| p.counters.time.as_secs_f64()),
                train_s: n
                    .predictor
                    .as_ref()
                    .map_or(0.0, |p| p.counters.train.as_secs_f64()),
                prediction_hits: n.predictor.as_ref().map_or(0, |p| p.counters.hits),
                prediction_misses: n.predictor.as_ref().map_or(0, |p| p.counters.misses),
                confidences: n
                    .predictor
                    .as_ref()
                    .map_or(Vec::new(), Predictor::confidences),
                peak_rss_kib,
                last_step: self.at.map_or(0, |(_, step)| step),
                // the outcome of a demonstrated last move, for a teacher whose mission ended
                // (when the field is small enough: decided by the field alone)
                last_snapshot: self
                    .at
                    .filter(|&(m, step)| step > 0 && self.last_request == Some((m, step - 1)))
                    .and(self.snapshot.as_ref().map(|(m, _)| m.clone()))
                    .filter(|s| {
                        frame(self.header(Kind::Report, mission, 0), s).len()
                            <= memas_bus::codec::HEADER_LEN + messages::MAX_REPORT_SNAPSHOT
                    }),
                ..n.predictor
                    .as_ref()
                    .map_or_else(Default::default, accuracy_report)
            },
            Brain::Predator(p) => messages::Report {
                codes: p.codes() as u32,
                rejected_frames: self.rejected_total(),
                rejected_by: self.rejected_list(),
                peak_rss_kib,
                ..messages::Report::default()
            },
        };
        // quiet to the navigators, who need it only at the next mission's first observation,
        // which the world sends once it has every report; the world is rung on this agent's
        // action service, which only it reads
        out.send_quiet(
            Topic::Reports,
            frame(self.header(Kind::Report, mission, 0), &body),
        );
        out.wake(Topic::Act(self.index as u32));
    }

    pub(super) fn status_frame(&self) -> (Topic, Vec<u8>) {
        let (mission, step) = self.at.unwrap_or((0, 0));
        let (role, id, sr, codes, served, received, confidences, moves) = match &self.brain {
            Brain::Navigator(n) => (
                "navigator",
                self.index,
                n.fitness(),
                n.codes() as u32,
                n.counters.demos_served,
                n.counters.demos_received,
                n.predictor
                    .as_ref()
                    .map_or(Vec::new(), Predictor::confidences),
                n.predictor.as_ref().map_or((0, 0), Predictor::moves),
            ),
            Brain::Predator(p) => (
                "predator",
                self.index - self.navigators,
                0.0,
                p.codes() as u32,
                0,
                0,
                Vec::new(),
                (0, 0),
            ),
        };
        let st = messages::Status {
            role: role.into(),
            id: id as u32,
            pid: std::process::id(),
            mission,
            step,
            success_rate: sr,
            codes,
            demos_served: served,
            demos_received: received,
            rejected_frames: self.rejected_total(),
            rejected_by: self.rejected_list(),
            done: self.shutdown,
            confidences,
            moves_checked: moves.0,
            moves_hit: moves.1,
        };
        (
            Topic::Status(self.index as u32),
            frame(self.header(Kind::Status, mission, step), &st),
        )
    }
}
