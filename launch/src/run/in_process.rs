//! `memas run`: every node of a scenario in one process over the in-memory transport, the
//! same code as `memas launch`'s processes (`crate::run::spawn`), so the same scenario and seed give
//! the same figures and digest either way; the mission callbacks both share.

use std::sync::atomic::Ordering;

use memas_agents::process::AgentNode;
use memas_bus::memory::{Hub, MemoryTransport};
use memas_bus::record::{FrameSink, Recorded};
use memas_bus::{Node, Transport};
use memas_world::process::{WorldNode, WorldResult};

use crate::run::end::{LaunchEnd, OnMission, Stop};
use crate::scenario::Scenario;
use crate::Failure;

/// A fresh run id: 12 hex digits from the clock and the pid.
pub fn new_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mixed = t ^ ((std::process::id() as u64) << 40) ^ t.rotate_left(17);
    format!("{:012x}", mixed & 0xffff_ffff_ffff)
}

/// Run every node of `sc` in this process over the in-memory transport (in turns on this thread,
/// or a thread each: `runtime.in_process_threads`).
pub fn run_in_process(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
) -> Result<WorldResult, Failure> {
    run_in_process_with(sc, run_id, on_mission, None)
}

/// [`run_in_process`] with a hook that sees every mission's field after each step.
pub fn run_in_process_with(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    on_step: Option<memas_world::process::StepHook>,
) -> Result<WorldResult, Failure> {
    run_nodes::<Vec<(memas_bus::Topic, Vec<u8>)>>(sc, run_id, on_mission, on_step, None, None)
        .map(|(r, _)| r)
}

/// [`run_in_process`] with every node's published frames given to its sink: `sinks[0]` the
/// world's, `sinks[1 + i]` agent i's (`memas run --record`, `memas replay`).
pub fn run_in_process_recorded<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    sinks: &mut [S],
) -> Result<WorldResult, Failure> {
    assert_eq!(sinks.len(), 1 + sc.agents(), "one sink per node");
    run_nodes(sc, run_id, on_mission, None, Some(sinks), None).map(|(r, _)| r)
}

/// `memas run`: the run in this process, through `sinks` when given, until it is over or
/// `stop` is set (Ctrl-C); then what was done, as a launch gives it.
pub fn run_in_process_until<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    sinks: Option<&mut [S]>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Result<LaunchEnd, Failure> {
    let (r, interrupted) = run_nodes(sc, run_id, on_mission, None, sinks, Some(stop))?;
    Ok(LaunchEnd {
        result: Some(Box::new(r)),
        stop: interrupted.then_some(Stop::Interrupted),
    })
}

fn run_nodes<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    on_step: Option<memas_world::process::StepHook>,
    sinks: Option<&mut [S]>,
    stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
) -> Result<(WorldResult, bool), Failure> {
    if !sc.external.is_empty() {
        return Err(Failure::Config(
            "external: an external agent runs as a process of its own: `memas launch`, not \
             a run in one process"
                .into(),
        ));
    }
    let hub = Hub::new();
    if let Some(f) = &stop {
        hub.stop_when(f.clone());
    }
    let agents_view = sc.agents_view();
    let mut agents: Vec<AgentNode> = (0..sc.agents())
        .map(|i| AgentNode::new(&agents_view, i, run_id))
        .collect::<Result<_, _>>()
        .map_err(Failure::Config)?;
    let mut world = WorldNode::new(sc.world(), run_id);
    if let Some(f) = on_mission {
        world = world.on_progress(move |pr| f(&pr));
    }
    if let Some(f) = on_step {
        world = world.on_step(f);
    }
    let world_t = hub.endpoint(&world.subscriptions());
    let agent_t: Vec<_> = agents
        .iter()
        .map(|a| hub.endpoint(&a.subscriptions()))
        .collect();
    let mut sinks: Vec<Option<&mut S>> = match sinks {
        Some(s) => s.iter_mut().map(Some).collect(),
        None => (0..=agents.len()).map(|_| None).collect(),
    };
    assert_eq!(sinks.len(), agents.len() + 1, "one sink per node");
    // the world first, then the agents in index order: sinks[0] is the world's
    let members: Vec<Member<'_, S>> = std::iter::once(world_t)
        .chain(agent_t)
        .zip(
            std::iter::once(&mut world as &mut (dyn Node + Send))
                .chain(agents.iter_mut().map(|a| a as &mut (dyn Node + Send))),
        )
        .zip(sinks.drain(..))
        .map(|((t, n), s)| (t, n, s))
        .collect();
    let failed = if sc.runtime.in_process_threads {
        in_threads(&hub, run_id, members)
    } else {
        in_turns(members)
    };
    if let Some(f) = failed {
        return Err(Failure::Io(f));
    }
    let interrupted = stop.is_some_and(|f| f.load(Ordering::Relaxed)) && !world.done();
    Ok((world.result(), interrupted))
}

/// A node of an in-process run: its endpoint, itself, and the sink of what it publishes.
type Member<'a, S> = (
    MemoryTransport,
    &'a mut (dyn Node + Send),
    Option<&'a mut S>,
);

/// `node`, recording what it publishes when it has a sink.
fn recorded<'a, S: FrameSink>(
    node: &'a mut dyn Node,
    sink: Option<&'a mut S>,
) -> Box<dyn Node + 'a> {
    match sink {
        Some(s) => Box::new(Recorded::new(node, s)),
        None => Box::new(node),
    }
}

/// Drive the nodes (the world first) from this thread, in turns
/// ([`memas_bus::memory::run_in_turns`]); what failed, naming the node.
fn in_turns<S: FrameSink>(members: Vec<Member<'_, S>>) -> Option<String> {
    let (mut ts, mut nodes): (Vec<MemoryTransport>, Vec<Box<dyn Node + '_>>) = members
        .into_iter()
        .map(|(t, n, s)| (t, recorded(n, s)))
        .unzip();
    let mut pairs: Vec<(&mut MemoryTransport, &mut dyn Node)> = ts
        .iter_mut()
        .zip(nodes.iter_mut().map(|n| &mut **n as &mut dyn Node))
        .collect();
    memas_bus::memory::run_in_turns(&mut pairs)
        .err()
        .map(|(i, e)| format!("{}: {e}", pairs[i].1.label()))
}

/// Drive each node (the world first) on a thread of its own; what failed, naming the node.
fn in_threads<S: FrameSink + Send>(
    hub: &Hub,
    run_id: u64,
    members: Vec<Member<'_, S>>,
) -> Option<String> {
    let failure: std::sync::Mutex<Option<String>> = Default::default();
    let mut members = members.into_iter();
    let (mut world_t, world, world_sink) = members.next().expect("the world");
    std::thread::scope(|s| {
        for (mut t, a, sink) in members {
            let failure = &failure;
            s.spawn(move || {
                let label = a.label();
                if let Err(e) = t.run(&mut *recorded(a, sink)) {
                    *failure.lock().unwrap() = Some(format!("{label}: {e}"));
                }
            });
        }
        if let Err(e) = world_t.run(&mut *recorded(world, world_sink)) {
            *failure.lock().unwrap() = Some(format!("world: {e}"));
            // unblock the agents: they exit on a shutdown
            hub.publish(
                memas_bus::Topic::Control,
                &memas_world::process::frame(
                    memas_bus::Header::new(
                        run_id,
                        memas_bus::messages::WORLD,
                        memas_bus::Kind::Control as u16,
                        0,
                        0,
                    ),
                    &memas_bus::messages::Control::Shutdown,
                ),
            );
        }
    });
    failure.into_inner().unwrap()
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_scenario_with_an_external_agent_is_refused_in_one_process() {
        let set = [
            r#"external.navigators=["x"]"#.to_string(),
            "missions=1".into(),
        ];
        let sc = crate::scenario::resolve(None, &set).unwrap();
        let e = super::run_in_process(&sc, 1, None).unwrap_err().to_string();
        assert!(
            e.contains("`memas launch`, not a run in one process"),
            "{e}"
        );
    }
}
