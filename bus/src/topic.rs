//! Service names and their QoS, sized from the number of agents (DESIGN.md: the iceoryx2
//! defaults fail past ~15 agents). Every publish–subscribe service has an event service of the
//! same name that its publishers notify after each send.

use serde::{Deserialize, Serialize};

/// One publish–subscribe service of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Topic {
    /// World → agent i: observations.
    Obs(u32),
    /// Agent i → world: actions (and the Hello of the start barrier).
    Act(u32),
    /// Students → teacher i: demonstration requests.
    DemoReq(u32),
    /// Teachers → student i: demonstrations.
    Demo(u32),
    /// Agent i → inspectors: status (history 1).
    Status(u32),
    /// Every agent → world and every agent: mission reports (fitness adverts).
    Reports,
    /// World → every agent: control (shutdown).
    Control,
    /// World → inspectors: status (history 1).
    WorldStatus,
    /// Every navigator → every navigator: PTL learning tuples.
    Ptl,
}

/// The doorbell slots of each agent's own services (obs, act, demo_req, demo, status) and of
/// the run's shared ones (reports, control, the world's status, PTL): [`Topic::slot`].
const PER_AGENT: usize = 5;
const SHARED: usize = 4;

/// A process of a run as a reader of its services: the one whose doorbell a publisher rings
/// (`crate::ipc::door`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reader {
    World,
    Agent(u32),
}

impl Reader {
    /// A dense index: the world 0, agent i i + 1.
    pub fn index(self) -> usize {
        match self {
            Reader::World => 0,
            Reader::Agent(i) => i as usize + 1,
        }
    }

    /// The reader a node subscribing to `topics` is: agent i if it reads agent i's
    /// observations, else the world if it reads an agent's actions — and only if every
    /// service it reads rings that reader's door. `None` for any other (a bridge reading for
    /// several far processes, a test's node), which waits on the services' own events.
    pub fn of(topics: &[Topic], agents: usize) -> Option<Reader> {
        let agent = topics.iter().find_map(|t| match t {
            Topic::Obs(i) => Some(Reader::Agent(*i)),
            _ => None,
        });
        let reader = agent.or_else(|| {
            topics
                .iter()
                .any(|t| matches!(t, Topic::Act(_)))
                .then_some(Reader::World)
        })?;
        topics
            .iter()
            .all(|t| t.slot(agents).is_some() && t.readers(agents).any(|r| r == reader))
            .then_some(reader)
    }
}

/// Subscriber and node slots left free for inspectors (`memas ps`, `iox2`, tests).
pub const SPARE: usize = 4;

/// Queue of one PTL connection. Unlike the other services, lockstep does not bound it by a
/// step: a navigator whose mission is over is not waited for, so the others may send it a
/// tuple set every step until the mission ends — at most `max_steps` + 2 in flight. So a PTL
/// scenario's `field.max_steps` must stay below this less 4 ([`PTL_MAX_STEPS`]).
pub const PTL_QUEUE: usize = 64;
/// The longest mission a PTL run allows (its queue holds every step of one).
pub const PTL_MAX_STEPS: u32 = (PTL_QUEUE - 4) as u32;

/// QoS of one service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    /// Per-subscriber queue depth.
    pub buffer: usize,
    pub history: usize,
    /// Slice length a publisher is created with, bytes: a frame and its tag.
    pub initial_slice: usize,
    /// Whether the publisher's data segment may grow (powers of two) for larger frames.
    /// Fixed-size services use a static segment: iceoryx2 0.10 can lose a chunk of a
    /// dynamic segment that a receiver had not mapped yet (seen here on `sim/control`).
    pub grows: bool,
}

impl Topic {
    /// The service name, e.g. `sim/agent/3/obs`.
    pub fn name(&self) -> String {
        self.to_string()
    }

    /// A compact code for logs: (variant, agent index or 0). Inverse of [`Topic::from_code`].
    pub fn code(&self) -> (u8, u32) {
        match *self {
            Topic::Obs(i) => (0, i),
            Topic::Act(i) => (1, i),
            Topic::DemoReq(i) => (2, i),
            Topic::Demo(i) => (3, i),
            Topic::Status(i) => (4, i),
            Topic::Reports => (5, 0),
            Topic::Control => (6, 0),
            Topic::WorldStatus => (7, 0),
            Topic::Ptl => (8, 0),
        }
    }

    /// The topic of a [`Topic::code`]; `None` for a code no topic has.
    pub fn from_code(variant: u8, index: u32) -> Option<Topic> {
        Some(match (variant, index) {
            (0, i) => Topic::Obs(i),
            (1, i) => Topic::Act(i),
            (2, i) => Topic::DemoReq(i),
            (3, i) => Topic::Demo(i),
            (4, i) => Topic::Status(i),
            (5, 0) => Topic::Reports,
            (6, 0) => Topic::Control,
            (7, 0) => Topic::WorldStatus,
            (8, 0) => Topic::Ptl,
            _ => return None,
        })
    }

    /// The status services of a run with `agents` agents: each agent's, then the world's.
    pub fn statuses(agents: usize) -> Vec<Topic> {
        let mut v: Vec<Topic> = (0..agents as u32).map(Topic::Status).collect();
        v.push(Topic::WorldStatus);
        v
    }

    /// Every service of a run with `agents` agents.
    pub fn all(agents: usize) -> Vec<Topic> {
        let mut v = Vec::new();
        for i in 0..agents as u32 {
            v.extend([
                Topic::Obs(i),
                Topic::Act(i),
                Topic::DemoReq(i),
                Topic::Demo(i),
                Topic::Status(i),
            ]);
        }
        v.extend([
            Topic::Reports,
            Topic::Control,
            Topic::WorldStatus,
            Topic::Ptl,
        ]);
        v
    }

    /// The number of doorbell slots of a run with `agents` agents: one per service
    /// ([`Topic::slot`]).
    pub fn slots(agents: usize) -> usize {
        PER_AGENT * agents + SHARED
    }

    /// This service's slot on a doorbell (`crate::ipc::door`), its place in [`Topic::all`];
    /// `None` for an agent the run does not have.
    pub fn slot(&self, agents: usize) -> Option<usize> {
        let n = agents;
        let each = |i: u32, k: usize| ((i as usize) < n).then_some(PER_AGENT * i as usize + k);
        match *self {
            Topic::Obs(i) => each(i, 0),
            Topic::Act(i) => each(i, 1),
            Topic::DemoReq(i) => each(i, 2),
            Topic::Demo(i) => each(i, 3),
            Topic::Status(i) => each(i, 4),
            Topic::Reports => Some(PER_AGENT * n),
            Topic::Control => Some(PER_AGENT * n + 1),
            Topic::WorldStatus => Some(PER_AGENT * n + 2),
            Topic::Ptl => Some(PER_AGENT * n + 3),
        }
    }

    /// The processes of the run that may read this service, whose doorbells its publishers
    /// ring (each door's mask keeps only the services its process reads). The status
    /// services' readers are inspectors, which poll.
    /// (An iterator, for a publisher asks at every send.)
    pub fn readers(&self, agents: usize) -> impl Iterator<Item = Reader> {
        let every = 0..agents as u32;
        let (world, agents) = match *self {
            Topic::Obs(i) | Topic::DemoReq(i) | Topic::Demo(i) => (false, i..i.saturating_add(1)),
            Topic::Act(_) => (true, 0..0),
            Topic::Reports => (true, every),
            Topic::Control | Topic::Ptl => (false, every),
            Topic::Status(_) | Topic::WorldStatus => (false, 0..0),
        };
        world
            .then_some(Reader::World)
            .into_iter()
            .chain(agents.map(Reader::Agent))
    }

    /// Whether frames on this service may come without a notification
    /// ([`crate::Outbox::send_quiet`]): PTL's tuple sets and the mission reports. A reader
    /// drains such a service at every wake, whichever service woke it.
    pub fn may_be_quiet(&self) -> bool {
        matches!(self, Topic::Ptl | Topic::Reports)
    }

    /// QoS for a run with `agents` agents. Point-to-point services leave room for a foreign
    /// publisher (tests) and inspectors; many-to-one services take a publisher per agent.
    pub fn qos(&self, agents: usize) -> Qos {
        let n = agents.max(1);
        let nodes = n + 1 + SPARE;
        // frames of fixed size (header + a few fields) fit in a static slice; observations,
        // requests and tuples grow with the field, the population and the snapshot.
        // `buffer` is the queue of one publisher–subscriber connection, and iceoryx2
        // preallocates subscribers × buffer × slice per publisher: a many-to-many service
        // sized with a buffer that grows with n holds O(n³) memory (5.7 GB at 192 agents).
        // Lockstep bounds what one publisher has in flight to one subscriber to a frame or
        // two per step (a request, a tuple set) or per mission (a report), so the queues are
        // constants with room to spare (PTL's bound is a mission, see PTL_QUEUE).
        let (max_publishers, max_subscribers, buffer, history, initial_slice, grows) = match self {
            Topic::Obs(_) => (2, 1 + SPARE, 8, 0, 4096, true),
            Topic::Act(_) => (2 + SPARE, 1 + SPARE, 64, 0, 256, false),
            Topic::DemoReq(_) => (n + SPARE, 1 + SPARE, 8, 0, 4096, true),
            Topic::Demo(_) => (n + SPARE, 1 + SPARE, 8, 0, 256, false),
            Topic::Status(_) | Topic::WorldStatus => (1 + SPARE, 2 * SPARE, 1, 1, 4096, false),
            Topic::Reports => (n + SPARE, n + 1 + SPARE, 8, 0, 4096, false),
            Topic::Ptl => (n + SPARE, n + SPARE, PTL_QUEUE, 0, 2048, true),
            Topic::Control => (1 + SPARE, n + SPARE, 8, 0, 256, false),
        };
        Qos {
            max_publishers,
            max_subscribers,
            max_nodes: nodes,
            buffer,
            history,
            // each frame's tag on top (crate::auth)
            initial_slice: initial_slice + crate::auth::TAG_LEN,
            grows,
        }
    }
}

/// The service's name (`sim/agent/3/obs`), written without allocating (a rejected frame's
/// count looks its entry up by it, [`crate::admit::Rejections::count`]).
impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Topic::Obs(i) => write!(f, "sim/agent/{i}/obs"),
            Topic::Act(i) => write!(f, "sim/agent/{i}/act"),
            Topic::DemoReq(i) => write!(f, "sim/agent/{i}/demo_req"),
            Topic::Demo(i) => write!(f, "sim/agent/{i}/demo"),
            Topic::Status(i) => write!(f, "sim/agent/{i}/status"),
            Topic::Reports => f.write_str("sim/reports"),
            Topic::Control => f.write_str("sim/control"),
            Topic::WorldStatus => f.write_str("sim/world/status"),
            Topic::Ptl => f.write_str("sim/ptl"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_service_has_its_own_slot_and_its_readers_read_it() {
        let all = Topic::all(6);
        let slots: Vec<usize> = all.iter().map(|t| t.slot(6).unwrap()).collect();
        assert_eq!(slots, (0..Topic::slots(6)).collect::<Vec<_>>());
        assert_eq!(Topic::Obs(6).slot(6), None);
        assert_eq!(
            Topic::Obs(2).readers(6).collect::<Vec<_>>(),
            [Reader::Agent(2)]
        );
        assert_eq!(
            Topic::Reports.readers(3).collect::<Vec<_>>(),
            [
                Reader::World,
                Reader::Agent(0),
                Reader::Agent(1),
                Reader::Agent(2)
            ]
        );
        assert_eq!(Topic::Ptl.readers(2).count(), 2);
        assert_eq!(Topic::Status(1).readers(2).count(), 0);
        let of = |t: &[Topic]| Reader::of(t, 6);
        assert_eq!(of(&[Topic::Control, Topic::Obs(3)]), Some(Reader::Agent(3)));
        assert_eq!(
            of(&[Topic::Act(0), Topic::Act(5), Topic::Reports]),
            Some(Reader::World)
        );
        assert_eq!(of(&[Topic::Control]), None);
        // a bridge reading for two far agents has no one door
        assert_eq!(of(&[Topic::Obs(1), Topic::Obs(2)]), None);
        assert_eq!(of(&[Topic::Obs(1), Topic::Act(2)]), None);
    }

    #[test]
    fn names_are_distinct_and_qos_grows_with_agents() {
        let all = Topic::all(6);
        let mut names: Vec<String> = all.iter().map(Topic::name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len());
        assert!(Topic::Reports.qos(96).max_publishers >= 96);
        assert!(Topic::Reports.qos(96).max_nodes > 96);
    }

    #[test]
    fn the_largest_report_and_status_fit_their_fixed_slices() {
        use crate::messages::{Report, Status, MAX_REJECTED_ENTRIES};
        let rejected: Vec<(String, u64)> = (0..MAX_REJECTED_ENTRIES)
            .map(|k| (format!("sim/agent/{:04}/demo_req: unexpected", k), u64::MAX))
            .collect();
        let h = crate::codec::Header::new(1, 2, 3, 4, 5);
        let report = Report {
            rejected_by: rejected.clone(),
            confidences: vec![-100; 16],
            model_moves_checked: vec![u64::MAX; 16],
            model_moves_hit: vec![u64::MAX; 16],
            confusion: vec![u64::MAX; 25],
            online_part_checked: vec![u64::MAX; 3],
            online_part_hit: vec![u64::MAX; 3],
            ..Report::default()
        };
        let status = Status {
            role: "navigator".into(),
            id: 4095,
            pid: u32::MAX,
            mission: u64::MAX,
            step: u32::MAX,
            success_rate: 1.0,
            codes: u32::MAX,
            demos_served: u64::MAX,
            demos_received: u64::MAX,
            rejected_frames: u64::MAX,
            done: true,
            rejected_by: rejected,
            confidences: vec![-100; 16],
            moves_checked: u64::MAX,
            moves_hit: u64::MAX,
        };
        let demo = crate::messages::Demo {
            corr: u64::MAX,
            action: 4,
            allowed: 31,
            predicted: vec![(u32::MAX, 4); crate::messages::MAX_TAUGHT_MOVES],
        };
        // on the wire every frame is followed by its tag (crate::auth)
        let tag = crate::auth::TAG_LEN;
        let d = crate::codec::encode(&h, &demo).unwrap().len() + tag;
        assert!(
            d <= Topic::Demo(0).qos(4096).initial_slice,
            "demo of {d} bytes"
        );
        let r = crate::codec::encode(&h, &report).unwrap().len() + tag;
        let s = crate::codec::encode(&h, &status).unwrap().len() + tag;
        // and with the largest snapshot a report may carry (its Option tag and body)
        let r = r + 1 + crate::messages::MAX_REPORT_SNAPSHOT;
        assert!(
            r <= Topic::Reports.qos(4096).initial_slice,
            "report of {r} bytes"
        );
        assert!(
            s <= Topic::Status(0).qos(4096).initial_slice,
            "status of {s} bytes"
        );
    }

    #[test]
    fn rejection_entries_beyond_the_limit_are_summed_under_other() {
        use crate::messages::{rejected_entries, MAX_REJECTED_ENTRIES, REJECTED_OTHER};
        let counts: std::collections::BTreeMap<String, u64> = (0..60u64)
            .map(|k| (format!("s{k:02}: magic"), k + 1))
            .collect();
        let v = rejected_entries(&counts);
        assert_eq!(v.len(), MAX_REJECTED_ENTRIES);
        assert_eq!(
            v.iter().map(|e| e.1).sum::<u64>(),
            counts.values().sum::<u64>()
        );
        // the largest counts are kept by name, the 13 smallest summed: 1 + … + 13
        assert!(v.contains(&("s59: magic".into(), 60)));
        assert!(v.contains(&(REJECTED_OTHER.into(), 91)));
        let few: std::collections::BTreeMap<String, u64> = [("a: x".to_string(), 2)].into();
        assert_eq!(rejected_entries(&few), vec![("a: x".to_string(), 2)]);
    }

    #[test]
    fn per_connection_queues_do_not_grow_with_the_agents() {
        // iceoryx2 preallocates subscribers × buffer × slice per publisher
        for t in [Topic::Reports, Topic::Ptl, Topic::DemoReq(0), Topic::Obs(0)] {
            assert_eq!(t.qos(6).buffer, t.qos(192).buffer, "{t:?}");
        }
    }
}
