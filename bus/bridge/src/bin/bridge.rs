//! One domain's bridge of a run spread over hosts (`memas_bridge`), started by
//! `memas launch --hosts`: it reads the run key on standard input like every process of the
//! run, relays the services that cross its domain over zenoh until SIGINT or SIGTERM, and says
//! what it relayed.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use memas_bridge::{self as bridge, BridgeSpec, Links, Placement};
use memas_bus::LoopTiming;

/// The bridge of one iceoryx2 domain of a run.
#[derive(Parser)]
struct Args {
    /// The run id (hex).
    #[arg(long)]
    run_id: String,
    /// The run's iceoryx2 config (its domain is set from `--domain`).
    #[arg(long)]
    iox_config: PathBuf,
    /// This bridge's domain.
    #[arg(long)]
    domain: usize,
    /// The domain of the world, then of each agent (navigators first), e.g. `0,0,0,0,1,1,1`.
    #[arg(long, value_delimiter = ',')]
    placement: Vec<usize>,
    /// Navigators among the agents.
    #[arg(long)]
    navigators: usize,
    /// A zenoh configuration file (JSON5) to start from.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// zenoh endpoints to listen on (`tcp/127.0.0.1:7447`).
    #[arg(long)]
    listen: Vec<String>,
    /// zenoh endpoints to connect to.
    #[arg(long)]
    connect: Vec<String>,
    /// Meet the run's other bridges through the zenoh router at this endpoint, as a client
    /// (instead of --listen and --connect).
    #[arg(long, conflicts_with_all = ["listen", "connect"])]
    router: Vec<String>,
    /// Each domain's host name, for the messages (`a,b`).
    #[arg(long, value_delimiter = ',')]
    host_names: Vec<String>,
}

fn main() -> ExitCode {
    let a = Args::parse();
    match run(&a) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "error: {e}");
            ExitCode::from(1)
        }
    }
}

fn run(a: &Args) -> Result<bridge::Relayed, String> {
    let key = memas_bus::process::begin()?;
    let Some((&world, agents)) = a.placement.split_first() else {
        return Err("--placement: the world's domain first, then each agent's".into());
    };
    let links = if a.router.is_empty() {
        Links::Peer {
            listen: a.listen.clone(),
            connect: a.connect.clone(),
        }
    } else {
        Links::Router(a.router.clone())
    };
    let spec = BridgeSpec {
        run_id: a.run_id.clone(),
        placement: Placement {
            world,
            agents: agents.to_vec(),
            navigators: a.navigators,
        },
        domain: a.domain,
        zenoh: bridge::zenoh_config(a.zenoh_config.as_deref(), &a.run_id, &links)
            .map_err(|e| e.to_string())?,
        timing: LoopTiming::bridge(),
        host_names: a.host_names.clone(),
    };
    let cfg = memas_bus::ipc::load_domain_config(&a.iox_config, &a.run_id, a.domain)
        .map_err(|e| e.to_string())?;
    bridge::run(spec, &cfg, key).map_err(|e| e.to_string())
}
