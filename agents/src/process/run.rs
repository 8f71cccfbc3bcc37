//! The `navigator` and `predator` binaries: the predictor a navigator builds from the
//! scenario's files, reading the scenario, and running the node over iceoryx2.

use std::time::Duration;

use crate::prediction::{build_models, Predictor, Training};
use crate::scenario::{AgentScenario, Opponents};
use crate::store;

use super::AgentNode;

/// Build navigator `index`'s behaviour predictor from the scenario: load D and/or the
/// predators' checkpoints, train the candidates (spec §5.1).
pub(super) fn predictor(sc: &AgentScenario, index: usize) -> Result<Option<Predictor>, String> {
    let spec = &sc.navigator.prediction;
    if !spec.enabled {
        return Ok(None);
    }
    let names = spec.models_of(index);
    if names.is_empty() && !spec.online {
        return Ok(None); // this navigator holds no model (e.g. Fig. 7's Navigator-Conv)
    }
    let need = spec.needs([index]);
    let data = if need.data {
        Some(store::load_opponent_data(spec.data_path()?)?)
    } else {
        None
    };
    let segments = match &data {
        None => Vec::new(),
        Some(d) => d.segments(spec.opponents, sc.world.predators, &spec.data)?,
    };
    let actual = if need.checkpoints {
        if sc.predator.checkpoints.is_empty() {
            return Err(
                "predator.checkpoints: the `actual` model needs the predators' checkpoints".into(),
            );
        }
        let cks = store::load_predators(
            std::path::Path::new(&sc.predator.checkpoints),
            sc.world.predators,
        )?;
        Some(cks.into_iter().map(|c| c.falcon).collect::<Vec<_>>())
    } else {
        None
    };
    let training = Training {
        segments,
        indexed: spec.opponents == Opponents::Indexed,
        readout: spec.readout,
        actual: actual.as_deref(),
        mlp: &sc.navigator.mlp,
        mlp_epochs: spec.mlp_epochs,
        seed: sc.world.seed,
        table_vigilance: spec.online_vigilance,
    };
    let (models, train) = build_models(names, &training, index)?;
    let mut p = Predictor::new(index, sc.world.seed, spec, models, train);
    if let (true, Some(d)) = (spec.online && spec.online_prime, &data) {
        let by = d.by_predator().filter(|s| s.len() == sc.world.predators);
        let by = by.ok_or_else(|| {
            format!(
                "navigator.prediction.online_prime: {} does not hold the moves of each of the {} predators apart",
                spec.data, sc.world.predators
            )
        })?;
        p.prime_online(&by);
    }
    Ok(Some(p))
}

/// An agent process's command line: ours (the `navigator` and `predator` binaries) and an
/// external agent's (`memas.agent.run`, which is also told its `--role`).
#[derive(clap::Parser)]
#[command(about = "A MeMAS-P agent process (started by `memas launch`)")]
pub struct AgentArgs {
    #[command(flatten)]
    pub common: memas_bus::process::ProcessArgs,
    /// The agent's index among its role (navigator 0.., predator 0..).
    #[arg(long)]
    pub index: usize,
    /// `navigator` or `predator`: given to an external agent's command (our binaries know).
    #[arg(long, hide = true)]
    pub role: Option<String>,
}

/// The `navigator` and `predator` binaries: run agent `--index` of a scenario over iceoryx2.
pub fn main(role: &str) -> std::process::ExitCode {
    use clap::Parser;
    let args = AgentArgs::parse();
    match run_agent(role, &args, None) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(why) => why.exit(),
    }
}

/// Run agent `args.index` of `role` (`navigator`, `predator`) over iceoryx2 until the run is
/// over, with `policy` in its place when given (an external agent): everything but the
/// decisions is this process's, as for ours.
pub fn run_agent(
    role: &str,
    args: &AgentArgs,
    policy: Option<Box<dyn crate::external::Policy>>,
) -> Result<(), memas_bus::process::Stopped> {
    use memas_bus::process::Stopped;
    let fail = |msg: String| Stopped::Failed(format!("{role} {}: {msg}", args.index));
    if role != "navigator" && role != "predator" {
        return Err(fail("the role is `navigator` or `predator`".into()));
    }
    let (sc, run_id, key) = memas_bus::process::start(&args.common, load_scenario).map_err(fail)?;
    let global = if role == "predator" {
        if args.index >= sc.world.predators {
            return Err(fail(format!("only {} predators", sc.world.predators)));
        }
        sc.world.navigators + args.index
    } else {
        if args.index >= sc.world.navigators {
            return Err(fail(format!("only {} navigators", sc.world.navigators)));
        }
        args.index
    };
    // training the candidates may outlast the start barrier's deadline: say so meanwhile
    let label = format!("{role}-{}", args.index);
    let made = memas_bus::process::setting_up(
        &args.common,
        &key,
        sc.agents(),
        sc.world.runtime.loop_timing(),
        &label,
        memas_bus::Topic::Act(global as u32),
        |k| super::hello_frame(run_id, global, role != "predator", k),
        || AgentNode::new(&sc, global, run_id),
    );
    let mut node = made.map_err(fail)?;
    if let Some(p) = policy {
        node = node.with_policy(p);
    }
    let served = memas_bus::process::serve(
        node,
        &args.common,
        key,
        sc.agents(),
        false,
        sc.world.runtime.loop_timing(),
        AgentNode::with_checkpoints,
        AgentNode::restore,
    );
    served.end?;
    // keep the bye's data segment mapped until the world has read it
    std::thread::sleep(Duration::from_millis(100));
    Ok(())
}

/// Read the agents' part of a scenario file, checked as the launcher checks it.
pub fn load_scenario(path: &std::path::Path) -> Result<AgentScenario, String> {
    let sc: AgentScenario = memas_bus::process::read_toml(path)?;
    sc.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(sc)
}
