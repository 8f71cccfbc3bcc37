//! `memas run`: every node of a scenario in one process over the in-memory transport, the
//! same code as `memas launch`'s processes (`crate::spawn`), so the same scenario and seed give
//! the same figures and digest either way; the mission callbacks both share.

use std::sync::atomic::Ordering;

use memas_agents::process::AgentNode;
use memas_bus::memory::Hub;
use memas_bus::record::{FrameSink, Recorded};
use memas_bus::{Node, Transport};
use memas_world::process::{WorldNode, WorldResult};

use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::Failure;

/// Missions per reported block.
pub use crate::blocks::{blocks, BLOCK};
pub use crate::run_files::{
    broker_config, clean_dead_runs, owner_only, remove_stale, stale_files, write_run_config,
    STALE_AFTER,
};
pub use crate::spawn::{
    bin_dir, hand_key, latest_checkpoint, launch, log_path, process_labels, LaunchEnd, Stop,
};
pub use crate::summary::{rejected_json, write_run_outputs};

/// A fresh run id: 12 hex digits from the clock and the pid.
pub fn new_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mixed = t ^ ((std::process::id() as u64) << 40) ^ t.rotate_left(17);
    format!("{:012x}", mixed & 0xffff_ffff_ffff)
}

/// Called at every mission end with the world's progress (missions done, recent success %,
/// at a block's end the block).
pub type OnMission = std::sync::Arc<dyn Fn(&memas_world::process::Progress) + Send + Sync>;

/// A mission callback that moves `p`'s bar and grows the run's `blocks.csv`.
pub fn bar_callback(p: &std::sync::Arc<Progress>, csv: crate::blocks::LiveCsv) -> OnMission {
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

/// Run every node of `sc` in this process over the in-memory transport (one thread each).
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
    let mut world_t = hub.endpoint(&world.subscriptions());
    let mut agent_t: Vec<_> = agents
        .iter()
        .map(|a| hub.endpoint(&a.subscriptions()))
        .collect();
    let (world_sink, mut agent_sinks): (Option<&mut S>, Vec<Option<&mut S>>) = match sinks {
        Some(s) => {
            let (w, rest) = s.split_first_mut().expect("one sink per node");
            (Some(w), rest.iter_mut().map(Some).collect())
        }
        None => (None, agents.iter().map(|_| None).collect()),
    };
    /// Run `node` over `t`, through its sink when it has one.
    fn run_one<S: FrameSink>(
        t: &mut memas_bus::memory::MemoryTransport,
        node: &mut dyn memas_bus::Node,
        sink: Option<&mut S>,
    ) -> Result<memas_bus::RunEnd, memas_bus::BusError> {
        match sink {
            Some(s) => t.run(&mut Recorded::new(node, s)),
            None => t.run(node),
        }
    }
    let failure: std::sync::Mutex<Option<String>> = Default::default();
    std::thread::scope(|s| {
        for ((a, t), sink) in agents
            .iter_mut()
            .zip(agent_t.iter_mut())
            .zip(agent_sinks.drain(..))
        {
            let failure = &failure;
            s.spawn(move || {
                let label = a.label();
                if let Err(e) = run_one(t, a, sink) {
                    *failure.lock().unwrap() = Some(format!("{label}: {e}"));
                }
            });
        }
        if let Err(e) = run_one(&mut world_t, &mut world, world_sink) {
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
    if let Some(f) = failure.into_inner().unwrap() {
        return Err(Failure::Io(f));
    }
    let interrupted = stop.is_some_and(|f| f.load(Ordering::Relaxed)) && !world.done();
    Ok((world.result(), interrupted))
}
