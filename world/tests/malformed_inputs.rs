//! Hostile input at the world's action service: one test per rule (issue 7). Each feeds one
//! bad frame to a world that is waiting for navigator 0's step-0 action and checks that the
//! frame is counted under its reason and dropped — the world still takes the good action that
//! follows.

use memas_bus::codec::{encode, Header, HEADER_LEN};
use memas_bus::messages::{self, Kind};
use memas_bus::{Node, Outbox, Topic};
use memas_world::process::WorldNode;
use memas_world::scenario::WorldScenario;

const RUN: u64 = 0xabc;

/// A world with one navigator, started and greeted: it has sent the step-0 observation.
fn world() -> WorldNode {
    let sc = WorldScenario {
        navigators: 1,
        predators: 0,
        missions: 1,
        ..WorldScenario::default()
    };
    let mut w = WorldNode::new(sc, RUN);
    let mut out = Outbox::default();
    w.start(&mut out);
    let hello = encode(
        &Header::new(RUN, 0, Kind::Hello as u16, 0, 0),
        &messages::Hello {
            role: 0,
            pid: 1,
            setting_up: 0,
        },
    )
    .unwrap();
    w.on_frame(Topic::Act(0), &hello, &mut out);
    assert!(
        out.take().iter().any(|(t, _)| *t == Topic::Obs(0)),
        "the world observes navigator 0 once it said hello"
    );
    w
}

fn act(run: u64, sender: u32, kind: u16, mission: u64, step: u32) -> Vec<u8> {
    encode(
        &Header::new(run, sender, kind, mission, step),
        &messages::Act { action: 2 },
    )
    .unwrap()
}

/// Feed `bad` on navigator 0's action service, then check it was counted as `reason` and
/// that a good action still goes in.
fn rejected_as(bad: &[u8], reason: &str) {
    rejected_on(Topic::Act(0), bad, reason)
}

fn rejected_on(topic: Topic, bad: &[u8], reason: &str) {
    let mut w = world();
    let mut out = Outbox::default();
    w.on_frame(topic, bad, &mut out);
    let key = format!("{}: {reason}", topic.name());
    let r = w.result().rejected;
    assert_eq!(r.get(&key), Some(&1), "{key} not counted once: {r:?}");
    assert_eq!(r.values().sum::<u64>(), 1, "counted once in all: {r:?}");
    w.on_frame(
        Topic::Act(0),
        &act(RUN, 0, Kind::Act as u16, 0, 0),
        &mut out,
    );
    assert_eq!(w.result().rejected.values().sum::<u64>(), 1);
    assert!(
        out.take().iter().any(|(t, _)| *t == Topic::Obs(0)),
        "the good action was taken: the next observation went out"
    );
}

#[test]
fn wrong_magic() {
    let mut f = act(RUN, 0, Kind::Act as u16, 0, 0);
    f[0] = b'X';
    rejected_as(&f, "magic");
}

#[test]
fn wrong_version() {
    let mut f = act(RUN, 0, Kind::Act as u16, 0, 0);
    f[4] = f[4].wrapping_add(1);
    rejected_as(&f, "version");
}

#[test]
fn wrong_run_id() {
    rejected_as(&act(RUN + 1, 0, Kind::Act as u16, 0, 0), "run_id");
}

#[test]
fn shorter_than_the_header() {
    rejected_as(
        &act(RUN, 0, Kind::Act as u16, 0, 0)[..HEADER_LEN - 1],
        "short",
    );
}

#[test]
fn length_larger_than_the_input() {
    // a report whose Vec `online_part_hit` has a length prefix promising more than the frame
    // holds; the prefix is found where an empty and a one-entry Vec encode differently
    let h = Header::new(RUN, 0, Kind::Report as u16, 0, 0);
    let mut f = encode(&h, &messages::Report::default()).unwrap();
    let one = messages::Report {
        online_part_hit: vec![0],
        ..messages::Report::default()
    };
    let g = encode(&h, &one).unwrap();
    let at = f.iter().zip(&g).position(|(a, b)| a != b).unwrap();
    f[at..at + 8].copy_from_slice(&1_000_000u64.to_le_bytes());
    rejected_on(Topic::Reports, &f, "body");
}

#[test]
fn body_missing() {
    rejected_as(&act(RUN, 0, Kind::Act as u16, 0, 0)[..HEADER_LEN], "body");
}

#[test]
fn trailing_bytes() {
    let mut f = act(RUN, 0, Kind::Act as u16, 0, 0);
    f.push(0);
    rejected_as(&f, "trailing");
}

#[test]
fn unknown_kind() {
    rejected_as(&act(RUN, 0, 999, 0, 0), "kind");
}

#[test]
fn a_kind_that_does_not_belong_on_the_service() {
    rejected_as(&act(RUN, 0, Kind::Obs as u16, 0, 0), "kind");
}

#[test]
fn step_from_the_future() {
    rejected_as(&act(RUN, 0, Kind::Act as u16, 0, 5), "stale");
}

#[test]
fn mission_from_the_future() {
    rejected_as(&act(RUN, 0, Kind::Act as u16, 3, 0), "stale");
}

#[test]
fn sender_that_does_not_own_the_service() {
    rejected_as(&act(RUN, 7, Kind::Act as u16, 0, 0), "sender");
}

#[test]
fn an_action_that_does_not_exist() {
    let f = encode(
        &Header::new(RUN, 0, Kind::Act as u16, 0, 0),
        &messages::Act { action: 9 },
    )
    .unwrap();
    rejected_as(&f, "action");
}

#[test]
fn step_from_the_past() {
    let mut w = world();
    let mut out = Outbox::default();
    // the good step-0 action: the world steps and observes navigator 0 at step 1
    w.on_frame(
        Topic::Act(0),
        &act(RUN, 0, Kind::Act as u16, 0, 0),
        &mut out,
    );
    assert!(out.take().iter().any(|(t, _)| *t == Topic::Obs(0)));
    // the same action again, now from the past
    w.on_frame(
        Topic::Act(0),
        &act(RUN, 0, Kind::Act as u16, 0, 0),
        &mut out,
    );
    let r = w.result().rejected;
    assert_eq!(r.get("sim/agent/0/act: stale"), Some(&1), "{r:?}");
    assert_eq!(r.values().sum::<u64>(), 1, "{r:?}");
}
