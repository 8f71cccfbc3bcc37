//! The `world` binary's `main`.

use std::time::Duration;

use super::WorldNode;
use crate::scenario::WorldScenario;

/// The `world` binary: run the world node of a scenario over iceoryx2, print progress lines
/// (`progress <done> <total> <recent success %>`, and at a block's end the block's five
/// outcome shares) for the launcher, write the result JSON.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    #[command(
        name = "world",
        about = "The MeMAS-P world process (started by `memas launch`)"
    )]
    struct Args {
        #[command(flatten)]
        common: memas_bus::process::ProcessArgs,
        /// Where to write the result (JSON).
        #[arg(long)]
        result: std::path::PathBuf,
    }
    let args = Args::parse();
    let fail = |msg: String| memas_bus::process::Stopped::Failed(msg).exit();
    let (sc, run_id, key) = match memas_bus::process::start(&args.common, load_scenario) {
        Ok(x) => x,
        Err(e) => return fail(e),
    };
    let agents = sc.agents();
    let timing = sc.runtime.loop_timing();
    let node = WorldNode::new(sc, run_id).on_progress(|p| {
        use std::io::Write;
        let mut o = std::io::stdout().lock();
        let _ = write!(
            o,
            "progress {} {} {:.2}",
            p.missions_done, p.missions, p.recent_success
        );
        for v in p.block.iter().flatten() {
            let _ = write!(o, " {v:.4}");
        }
        let _ = writeln!(o);
        let _ = o.flush();
    });
    let served = memas_bus::process::serve(
        node,
        &args.common,
        key,
        agents,
        true,
        timing,
        WorldNode::with_checkpoints,
        WorldNode::restore,
    );
    // the result, also of a run stopped half-way: the missions done are not lost (issue 13);
    // the launcher knows whether the run was complete
    if let Some(node) = &served.node {
        let json = serde_json::to_vec_pretty(&node.result()).expect("result serialises");
        if let Err(e) = memas_bus::files::write_atomic(&args.result, &json) {
            return fail(format!("{}: {e}", args.result.display()));
        }
    }
    match served.end {
        Ok(()) => {
            // give the agents a moment to read the shutdown before this process's services go
            std::thread::sleep(Duration::from_millis(200));
            std::process::ExitCode::SUCCESS
        }
        Err(why) => why.exit(),
    }
}

/// Read the world's part of a scenario file.
pub fn load_scenario(path: &std::path::Path) -> Result<WorldScenario, String> {
    let sc: WorldScenario = memas_bus::process::read_toml(path)?;
    sc.validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(sc)
}
