//! The protocol's messages: plain data, converted to and from the world and agent types by
//! their process loops (docs/protocol.md). Every frame is a [`crate::codec::Header`] followed by
//! one of these bodies; the header's `kind` says which.

use serde::{Deserialize, Serialize};

/// The header `sender` of the world process.
pub const WORLD: u32 = u32::MAX;

/// Message kinds (the header's `kind` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u16)]
pub enum Kind {
    Hello = 1,
    Obs = 2,
    Act = 3,
    Report = 4,
    DemoRequest = 5,
    Demo = 6,
    Control = 7,
    Status = 8,
    Tuples = 9,
    Heartbeat = 10,
}

impl Kind {
    pub fn from_u16(k: u16) -> Option<Kind> {
        Some(match k {
            1 => Kind::Hello,
            2 => Kind::Obs,
            3 => Kind::Act,
            4 => Kind::Report,
            5 => Kind::DemoRequest,
            6 => Kind::Demo,
            7 => Kind::Control,
            8 => Kind::Status,
            9 => Kind::Tuples,
            10 => Kind::Heartbeat,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Kind::Hello => "hello",
            Kind::Obs => "obs",
            Kind::Act => "act",
            Kind::Report => "report",
            Kind::DemoRequest => "demo_request",
            Kind::Demo => "demo",
            Kind::Control => "control",
            Kind::Status => "status",
            Kind::Tuples => "tuples",
            Kind::Heartbeat => "heartbeat",
        }
    }
}

/// Agent → world, after every port of the agent exists: the start barrier (`setting_up` 0,
/// repeated until the first observation); and before, while the agent still sets up (trains
/// its candidate models), a sign of life every second with `setting_up` = 1, 2, … — a count
/// that must grow, so that a replayed frame is nothing new to the barrier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hello {
    /// 0 = navigator, 1 = predator.
    pub role: u8,
    pub pid: u32,
    /// 0: ready. k > 0: still setting up, the k-th sign of life.
    pub setting_up: u64,
}

/// One body of a snapshot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyMsg {
    pub role: u8,
    pub x: i32,
    pub y: i32,
    pub heading: u8,
    /// 0 = active, else the outcome code.
    pub ended: u8,
}

/// The physical state an agent needs for virtual moves (behaviour prediction).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SnapshotMsg {
    pub width: i32,
    pub height: i32,
    pub mines: Vec<(i32, i32)>,
    pub flag: (i32, i32),
    pub bodies: Vec<BodyMsg>,
}

/// World → agent: its observation for (mission, step) of the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obs {
    pub active: bool,
    pub reward: f64,
    /// 0 = continue, 1 = terminal success, 2 = terminal failure.
    pub transition: u8,
    /// 0 = none, else the outcome code.
    pub outcome: u8,
    pub state: Vec<f64>,
    /// Valid actions as a 5-bit mask.
    pub valid: u8,
    /// Every round of navigator observations since this agent's previous observation (which
    /// navigators were observed at which mission and step): Parallel Transfer Learning merges
    /// their tuples, in order, before this observation.
    pub prev_rounds: Vec<Round>,
    pub snapshot: Option<SnapshotMsg>,
}

/// One round of navigator observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Round {
    pub mission: u64,
    pub step: u32,
    pub navigators: Vec<u32>,
}

/// Navigator → every navigator (PTL, spec §7): the learning tuples it presented to its own
/// FALCON at the observation (mission, step) of the header — possibly none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tuples {
    pub tuples: Vec<Tuple>,
}

/// One learning tuple (s, a, Qnew).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tuple {
    pub state: Vec<f64>,
    pub action: u8,
    pub q: f64,
}

/// Agent → world: the action for (mission, step) of the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Act {
    pub action: u8,
}

/// Agent → world and every agent, at each mission end: the fitness advert and the counters the
/// summary reports. Fields added since a stored result was written read as their defaults in
/// self-describing formats (a finished experiment run's JSON); the wire format (bincode, by
/// position) is unchanged by the attribute.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct Report {
    /// Success rate over the last 100 missions, in [0, 1].
    pub fitness: f64,
    pub codes: u32,
    pub demos_requested: u64,
    pub demos_received: u64,
    pub demos_served: u64,
    pub rejected_frames: u64,
    pub eps_action: f64,
    /// Advice Exchange qualities (spec §6): current, average and best; 0 outside AE.
    pub cq: f64,
    pub aq: f64,
    pub bq: f64,
    /// Learning tuples received and merged (PTL).
    pub tuples_merged: u64,
    /// Behaviour prediction (Table 3): prediction events (PN), seconds in the prediction loop
    /// (PT), seconds of candidate training (MT), scored hits and misses, and each candidate
    /// model's confidence; zero / empty without prediction.
    pub predictions: u64,
    pub prediction_s: f64,
    pub train_s: f64,
    pub prediction_hits: u64,
    pub prediction_misses: u64,
    /// Peak resident memory of the agent's process (VmHWM), KiB.
    pub peak_rss_kib: u64,
    /// `rejected_frames` per service and reason (`("sim/agent/0/obs: stale", 2)`).
    pub rejected_by: Vec<(String, u64)>,
    pub confidences: Vec<i32>,
    /// Exact-move accuracy of behaviour prediction (predict-then-score, whatever the
    /// confidence score): predictions of a predator's move checked against the move it made,
    /// and those that named it; in total and per model (in `confidences`' order).
    pub moves_checked: u64,
    pub moves_hit: u64,
    pub model_moves_checked: Vec<u64>,
    pub model_moves_hit: Vec<u64>,
    /// `confusion[5 · predicted + actual]`: the checked predictions by predicted and actual
    /// move (actions 0–4, LEFT … RIGHT); empty without prediction.
    pub confusion: Vec<u64>,
    /// Predator moves reconstructed from consecutive snapshots, and those that could not be.
    pub observed_moves: u64,
    pub skipped_moves: u64,
    /// The online model's predict-then-update accuracy over every observed predator move.
    pub online_checked: u64,
    pub online_hits: u64,
    /// The online model's checked predictions and hits by the part that answered: the
    /// exact-state table, the supervised-ART fallback, the action frequencies.
    pub online_part_checked: Vec<u64>,
    pub online_part_hit: Vec<u64>,
    /// A navigator that may be a student (MeMAS with prediction): the snapshot of its last
    /// observation of the mission and that observation's step. A teacher whose own mission
    /// ended earlier scores its predictions for the student's last move on it.
    pub last_step: u32,
    pub last_snapshot: Option<SnapshotMsg>,
    /// Predator moves the online model learnt from teachers' demonstrations
    /// (`teach_models`), and those refused (a body that is not a predator, an invalid move).
    pub taught_moves: u64,
    pub taught_refused: u64,
    /// Predator models the online model's drift detector reset (`online_forget = "ddm"`).
    pub online_resets: u64,
    /// Can this navigator demonstrate? An external policy without `demonstrate` cannot: it is
    /// never chosen as a teacher (agents::machine::Peer).
    pub teaches: bool,
}

/// Student → teacher: "what would you do in my state?"
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoRequest {
    /// Correlation id, echoed in the answer.
    pub corr: u64,
    pub teacher: u32,
    pub state: Vec<f64>,
    pub valid: u8,
    pub snapshot: Option<SnapshotMsg>,
}

/// Teacher → student: the demonstrated action for the request `corr`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    pub corr: u64,
    pub action: u8,
    /// The actions the teacher's behaviour prediction kept for the student (5-bit mask; all
    /// of the student's valid actions without prediction): variation draws from these.
    pub allowed: u8,
    /// With `navigator.prediction.teach_models`: the teacher's predicted move of each detected
    /// predator (body index, action) after the demonstrated move; empty otherwise.
    pub predicted: Vec<(u32, u8)>,
}

/// A report carries its navigator's last snapshot only when the snapshot's body encodes in at
/// most this many bytes: the largest report without it stays within the report's fixed
/// slice with this much to spare (checked in `topic.rs`), and whether a snapshot goes with
/// a report depends on the field alone, never on how many frames were rejected.
pub const MAX_REPORT_SNAPSHOT: usize = 768;

/// At most this many taught moves go with a demonstration (its slice is fixed).
pub const MAX_TAUGHT_MOVES: usize = 16;

/// World → all agents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// World → agents: the run is over, exit cleanly.
    Shutdown,
    /// Agent → world (on its action service): shutdown received; the world exits once every
    /// agent has said it, so no agent misses the shutdown because the world left first.
    Bye,
}

/// Any process → inspectors (`memas ps`): what it is doing now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    pub role: String,
    pub id: u32,
    pub pid: u32,
    pub mission: u64,
    pub step: u32,
    pub success_rate: f64,
    pub codes: u32,
    pub demos_served: u64,
    pub demos_received: u64,
    pub rejected_frames: u64,
    pub done: bool,
    /// `rejected_frames` per service and reason.
    pub rejected_by: Vec<(String, u64)>,
    /// Each candidate opponent model's confidence (behaviour prediction); empty without.
    pub confidences: Vec<i32>,
    /// Exact-move predictions checked and hit so far (`Report::moves_checked`).
    pub moves_checked: u64,
    pub moves_hit: u64,
}

/// Bridge → the run's other bridges, on zenoh only (key `alive/<domain>`, the header's
/// `sender` the domain; the crate memas-bridge): "this bridge is alive now". `nonce` is fresh
/// at every beat and `seq` counts the beats (a run key has one bridge per domain, so a larger
/// `seq` is a newer beat); `echoes` holds, for each other domain, the nonce of the newest beat
/// this bridge heard from it. A beat proves its sender alive to a domain only by echoing a
/// nonce that domain issued recently, so a beat replayed by anyone proves nothing new
/// (issue 29).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Heartbeat {
    pub nonce: u64,
    pub seq: u64,
    pub echoes: Vec<(u32, u64)>,
}

/// Most echoes a heartbeat carries (one per other domain).
pub const MAX_ECHOES: usize = 64;

/// Any message body, for tools that read frames of every kind (`memas replay`, fuzzing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Body {
    Hello(Hello),
    Obs(Obs),
    Act(Act),
    /// Boxed: a report is far larger than the other bodies (the encoding is the same).
    Report(Box<Report>),
    DemoRequest(DemoRequest),
    Demo(Demo),
    Control(Control),
    Status(Status),
    Tuples(Tuples),
    Heartbeat(Heartbeat),
}

/// Most `(service: reason, count)` entries a report or status carries; the rest are summed
/// under [`REJECTED_OTHER`], so the frame stays within its service's fixed slice.
pub const MAX_REJECTED_ENTRIES: usize = 48;
/// The key of the summed remainder.
pub const REJECTED_OTHER: &str = "other";

/// `counts` as at most [`MAX_REJECTED_ENTRIES`] entries, sorted by key: the largest counts
/// (ties to the first key) and the sum of the rest under [`REJECTED_OTHER`].
pub fn rejected_entries(counts: &std::collections::BTreeMap<String, u64>) -> Vec<(String, u64)> {
    let mut v: Vec<(String, u64)> = counts.iter().map(|(k, c)| (k.clone(), *c)).collect();
    if v.len() > MAX_REJECTED_ENTRIES {
        v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        let rest: u64 = v[MAX_REJECTED_ENTRIES - 1..].iter().map(|e| e.1).sum();
        v.truncate(MAX_REJECTED_ENTRIES - 1);
        v.push((REJECTED_OTHER.to_string(), rest));
        v.sort();
    }
    v
}

/// Fields whose value depends on the machine or the moment, not on the config and seed
/// (a pid, a wall-clock duration): a replay does not compare them. As `(kind, field)`.
pub const VOLATILE_FIELDS: &[(Kind, &str)] = &[
    (Kind::Hello, "pid"),
    (Kind::Status, "pid"),
    (Kind::Report, "prediction_s"),
    (Kind::Report, "train_s"),
    (Kind::Report, "peak_rss_kib"),
];

/// Kinds whose number of frames depends on timing (the start barrier's hello retries, the
/// shutdown the world repeats until every agent said bye, the inspectors' status): a replay
/// skips them.
pub const TIMING_KINDS: &[Kind] = &[Kind::Hello, Kind::Control, Kind::Status];

/// Decode a frame of any kind: the header says which body follows. Total, like
/// [`crate::codec::decode`].
pub fn decode_any(bytes: &[u8]) -> Result<(crate::codec::Header, Body), crate::codec::CodecError> {
    use crate::codec::{decode, decode_header, CodecError};
    let h = decode_header(bytes)?;
    let kind = Kind::from_u16(h.kind).ok_or(CodecError::Kind(h.kind))?;
    let body = match kind {
        Kind::Hello => Body::Hello(decode(bytes)?.1),
        Kind::Obs => Body::Obs(decode(bytes)?.1),
        Kind::Act => Body::Act(decode(bytes)?.1),
        Kind::Report => Body::Report(Box::new(decode(bytes)?.1)),
        Kind::DemoRequest => Body::DemoRequest(decode(bytes)?.1),
        Kind::Demo => Body::Demo(decode(bytes)?.1),
        Kind::Control => Body::Control(decode(bytes)?.1),
        Kind::Status => Body::Status(decode(bytes)?.1),
        Kind::Tuples => Body::Tuples(decode(bytes)?.1),
        Kind::Heartbeat => Body::Heartbeat(decode(bytes)?.1),
    };
    Ok((h, body))
}
