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
        Some(d) => d.segments(spec.opponents, sc.predators, &spec.data)?,
    };
    let actual = if need.checkpoints {
        if sc.predator.checkpoints.is_empty() {
            return Err(
                "predator.checkpoints: the `actual` model needs the predators' checkpoints".into(),
            );
        }
        let cks =
            store::load_predators(std::path::Path::new(&sc.predator.checkpoints), sc.predators)?;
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
        seed: sc.seed,
        table_vigilance: spec.online_vigilance,
    };
    let (models, train) = build_models(names, &training, index)?;
    Ok(Some(Predictor::new(index, sc.seed, spec, models, train)))
}

/// The `navigator` and `predator` binaries: run agent `--index` of a scenario over iceoryx2.
pub fn main(role: &str) -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    #[command(about = "A MeMAS-P agent process (started by `memas launch`)")]
    struct Args {
        #[command(flatten)]
        common: memas_bus::process::ProcessArgs,
        /// The agent's index among its role (navigator 0.., predator 0..).
        #[arg(long)]
        index: usize,
    }
    let args = Args::parse();
    let fail = |msg: String| {
        memas_bus::process::Stopped::Failed(format!("{role} {}: {msg}", args.index)).exit()
    };
    let (sc, run_id, key) = match memas_bus::process::start(&args.common, load_scenario) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let global = if role == "predator" {
        if args.index >= sc.predators {
            return fail(format!("only {} predators", sc.predators));
        }
        sc.navigators + args.index
    } else {
        if args.index >= sc.navigators {
            return fail(format!("only {} navigators", sc.navigators));
        }
        args.index
    };
    // training the candidates may outlast the start barrier's deadline: say so meanwhile
    let label = format!("{role}-{}", args.index);
    let made = memas_bus::process::setting_up(
        &args.common,
        &key,
        sc.agents(),
        &label,
        memas_bus::Topic::Act(global as u32),
        |k| super::hello_frame(run_id, global, role != "predator", k),
        || AgentNode::new(&sc, global, run_id),
    );
    let node = match made {
        Ok(n) => n,
        Err(e) => return fail(e),
    };
    let served = memas_bus::process::serve(
        node,
        &args.common,
        key,
        sc.agents(),
        false,
        sc.runtime.loop_timing(),
        AgentNode::with_checkpoints,
        AgentNode::restore,
    );
    match served.end {
        Ok(()) => {
            // keep the bye's data segment mapped until the world has read it
            std::thread::sleep(Duration::from_millis(100));
            std::process::ExitCode::SUCCESS
        }
        Err(why) => why.exit(),
    }
}

/// Read the agents' part of a scenario file.
pub fn load_scenario(path: &std::path::Path) -> Result<AgentScenario, String> {
    memas_bus::process::read_toml(path)
}
