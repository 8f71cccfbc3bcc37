//! The flag definitions of `memas` (clap), apart from what the commands do (`commands.rs`);
//! docs/cli.md is generated from them.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "memas",
    version,
    about = "MeMAS-P: memetic multi-agent demonstration learning with behaviour prediction"
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) cmd: Cmd,
}

#[derive(Subcommand)]
pub(crate) enum Cmd {
    /// The classic minefield task in one process: the 2008 NTU simulator's task
    /// (docs/results/classic.md).
    Classic(ClassicArgs),
    /// The live system: one world process and one process per navigator and predator over
    /// iceoryx2.
    Launch(LiveArgs),
    /// The same scenario with the same code in one process (in-memory transport).
    Run(LiveArgs),
    /// A launch's learnt navigators, greedy and frozen (learning nothing, no demonstrations),
    /// against fresh missions and the run's predators: a run of its own, in one process.
    Evaluate(EvaluateArgs),
    /// The paper's experiments over many seeds (fig4, fig5, table2, table3, fig6, fig7), the
    /// opponent-model experiments (opponents, drift), PTL under its readings (ptl) and scaling.
    Experiment(ExperimentArgs),
    /// Every figure and table of the paper from one command (the classic task, Fig. 4–7,
    /// Tables 2–3): planned once with shared runs and predator sets, resumable; `report.md`
    /// and `report.html` put the paper's claims beside ours.
    Reproduce(ReproduceArgs),
    /// Pre-train the FALCON predators against conventional navigators, freeze them, and record
    /// their ⟨S, A, R⟩ instances as the opponent data D (docs/results/predators.md).
    TrainPredators(TrainArgs),
    /// Train candidate opponent models on opponent data D and report, per model, the training
    /// time (MT), its size and how often it predicts the recorded action, on D and on a
    /// held-out tail of D.
    Models(ModelsArgs),
    /// A picture of one mission of a run (grid, mines, flag, paths, headings, outcomes),
    /// re-simulated from the run's scenario and seed.
    Render(RenderArgs),
    /// Re-run a recorded run (`launch --record` or `run --record`) in one process and check
    /// that every message equals its log; recompute its metrics from the log.
    Replay(ReplayArgs),
    /// One line per process of a live (or finished) launch.
    Ps(PsArgs),
    /// A live view of a launch, refreshed every second: per process CPU %, memory, mission,
    /// step, success rate, F2 nodes, demonstrations and model confidences.
    Top(TopArgs),
    /// The run folders in DIR (default `runs`): kind, seed, status, success, digest.
    Runs(RunsArgs),
    /// A run's process logs (every process's, or one's), `--follow` while it runs.
    Logs(LogsArgs),
    /// Print the frames published on a live service of a launch, decoded (e.g.
    /// `sim/agent/0/obs`; unchecked: an inspector holds no run key).
    Echo(TapArgs),
    /// Frames per second on a live service of a launch, and their size, a line a second.
    Hz(TapArgs),
    /// The live launch as a graph: its processes and services, and on each service who
    /// publishes, who subscribes and at what rate; as text, and as a picture with --out.
    Graph(GraphArgs),
    /// Stop the command running in a run folder (SIGTERM: a launch stops every process and
    /// keeps what was done), and wait until it has.
    Stop(StopArgs),
    /// Micro and macro benchmarks; JSON on standard output with --json.
    Bench(BenchArgs),
    /// A zenoh router that runs over hosts can share (`[zenoh] router` in a hosts file): each
    /// run's bridges meet through it under the run's own namespace. Runs until Ctrl-C.
    Router(RouterArgs),
    /// A host's share of a run over hosts, started on that host by the `start` command of the
    /// hosts file (e.g. over ssh): it takes its ticket from the launcher on standard input,
    /// runs the host's bridge and processes, and reports to the launcher until it stops.
    Join(JoinArgs),
    /// The echo process of `memas bench ipc` (internal).
    #[command(hide = true)]
    BenchEcho(EchoArgs),
}

#[derive(clap::Args)]
pub(crate) struct RunsArgs {
    /// The folder whose run folders to list.
    #[arg(default_value = "runs")]
    pub(crate) dir: PathBuf,
}

#[derive(clap::Args)]
pub(crate) struct LogsArgs {
    /// The run folder of a `memas launch`.
    pub(crate) run_dir: PathBuf,
    /// One process (`world`, `navigator-0`, `predator-2`, …); default every one.
    pub(crate) process: Option<String>,
    /// Keep printing what the processes log until the run ends (or Ctrl-C).
    #[arg(long, short)]
    pub(crate) follow: bool,
}

#[derive(clap::Args)]
pub(crate) struct TapArgs {
    /// The run folder of a live `memas launch`.
    pub(crate) run_dir: PathBuf,
    /// The service (e.g. `sim/agent/0/obs`); without one, `memas echo` lists the run's
    /// services, one per line.
    pub(crate) service: Option<String>,
    /// Stop after this many frames (echo).
    #[arg(long)]
    pub(crate) count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, default_value_t = 10.0)]
    pub(crate) seconds: f64,
}

#[derive(clap::Args)]
pub(crate) struct EvaluateArgs {
    /// The run folder of a `memas launch` (its navigators' checkpoints are in RUN_DIR/ckpt).
    pub(crate) run_dir: PathBuf,
    /// Fresh missions to evaluate on (the field's stream `evaluate`, never the run's).
    #[arg(long, default_value_t = 100)]
    pub(crate) missions: u64,
    /// Output folder (default runs/evaluate-<UTC timestamp>/).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Replace the evaluation already in --out.
    #[arg(long)]
    pub(crate) force: bool,
    /// One process per navigator and predator (as `memas launch`), not one process.
    #[arg(long)]
    pub(crate) launch: bool,
}

#[derive(clap::Args)]
pub(crate) struct GraphArgs {
    /// The run folder of a live `memas launch` (also over hosts).
    pub(crate) run_dir: PathBuf,
    /// Count each service's frames for this many seconds.
    #[arg(long, default_value_t = 2.0)]
    pub(crate) seconds: f64,
    /// Also draw the graph: FILE.svg or FILE.png.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct JoinArgs {
    /// The folder of this host's share (its scenario, files, logs); default: a folder of the
    /// run and the host under the temporary folder.
    #[arg(long)]
    pub(crate) dir: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct RouterArgs {
    /// zenoh endpoints to listen on, e.g. `tcp/0.0.0.0:7447` (at least one); in a build with
    /// `--features memas-bridge/tls`, `quic/0.0.0.0:7447` (TLS 1.3: with `enable_mtls` in the
    /// zenoh file, only clients holding a certificate of its authority get in).
    #[arg(long, required = true)]
    pub(crate) listen: Vec<String>,
    /// A zenoh configuration file (JSON5) to start from; its mode becomes `router` (default:
    /// the project's own, broker-config/zenoh.json5, built in).
    #[arg(long)]
    pub(crate) zenoh_config: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct StopArgs {
    /// The run folder.
    pub(crate) run_dir: PathBuf,
    /// How long to wait for the command to stop, in seconds.
    #[arg(long, default_value_t = 60)]
    pub(crate) wait: u64,
}

#[derive(clap::Args)]
pub(crate) struct EchoArgs {
    #[arg(long, required_unless_present_any = ["os_floor", "pipe_floor"])]
    pub(crate) run_id: Option<String>,
    #[arg(long, required_unless_present_any = ["os_floor", "pipe_floor"])]
    pub(crate) iox_config: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub(crate) agents: usize,
    #[arg(long, default_value_t = 0)]
    pub(crate) index: u32,
    /// The minimal iceoryx2 echo (no transport of ours; `--run-id` names its services).
    #[arg(long)]
    pub(crate) bare: bool,
    /// The operating system's floor: a Unix-datagram echo on a socket in this folder (no
    /// iceoryx2).
    #[arg(long, conflicts_with_all = ["bare", "run_id", "iox_config"])]
    pub(crate) os_floor: Option<PathBuf>,
    /// The pipe floor, near a futex's wake-up: a pipe echo, 8-byte values from standard input
    /// back on standard output (no iceoryx2).
    #[arg(long, conflicts_with_all = ["bare", "run_id", "iox_config", "os_floor"])]
    pub(crate) pipe_floor: bool,
}

#[derive(clap::Args)]
pub(crate) struct ExperimentArgs {
    /// fig4, fig5, table2, table3, fig6, fig7, opponents, drift, ptl, scaling.
    pub(crate) name: String,
    #[arg(long, default_value_t = 30)]
    pub(crate) seeds: u64,
    /// The first root seed; the seeds are SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Missions per run (default 3000; scaling: 200).
    #[arg(long)]
    pub(crate) missions: Option<u64>,
    /// Scaling: the agent counts to run (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub(crate) agents: Vec<usize>,
    /// Runs in parallel (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Run every node in one process (in-memory transport) instead of one process each.
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Override any scenario key of every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Missions per reported block of every run and of the experiment's curves (the
    /// scenario's `block`, 100; changes no result).
    #[arg(long)]
    pub(crate) block: Option<u64>,
    /// Predator experiments: pre-training missions of each seed's predators.
    #[arg(long, default_value_t = 3000)]
    pub(crate) train_missions: u64,
    /// Predator experiments: recording missions of the opponent data D.
    #[arg(long, default_value_t = 500)]
    pub(crate) record_missions: u64,
    /// Run only these runs of the experiment (comma-separated, e.g. `conv,memas`).
    #[arg(long, value_delimiter = ',')]
    pub(crate) only: Vec<String>,
    /// Predator experiments: the predators to use — a folder of `memas train-predators
    /// --out` (one set, for one seed), or a folder of per-seed sets seed-<S>/ (default
    /// OUT/predators, where the missing sets are made). Experiments with the same field and
    /// missions can share one (one experiment at a time: two running at once would both
    /// make a missing set). A set it lacks is an error, unless --make-predators.
    #[arg(long)]
    pub(crate) predators: Option<PathBuf>,
    /// With --predators: train the sets that folder lacks (seed-<S>/ each).
    #[arg(long, requires = "predators")]
    pub(crate) make_predators: bool,
    /// Output folder (default runs/experiment-<name>-<UTC timestamp>/); reuse it to resume.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Redo the finished runs in --out that were made with another configuration (without
    /// it, they are listed and nothing runs).
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(clap::Args)]
pub(crate) struct ReproduceArgs {
    #[arg(long, default_value_t = 30)]
    pub(crate) seeds: u64,
    /// The first root seed; the seeds are SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Missions per run (and trials of the classic task).
    #[arg(long, default_value_t = 3000)]
    pub(crate) missions: u64,
    /// Pre-training missions of each seed's predators.
    #[arg(long, default_value_t = 3000)]
    pub(crate) train_missions: u64,
    /// Recording missions of the opponent data D.
    #[arg(long, default_value_t = 500)]
    pub(crate) record_missions: u64,
    /// Run every node in one process (in-memory transport) instead of one process each.
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Runs in parallel (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Override any scenario key of every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Only these experiments (comma-separated: classic, fig4, fig5, table2, fig6, table3, fig7).
    #[arg(long, value_delimiter = ',')]
    pub(crate) only: Vec<String>,
    /// Output folder; reuse it to resume.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Redo the finished runs in --out that were made with another configuration (without
    /// it, they are listed and nothing runs).
    #[arg(long)]
    pub(crate) force: bool,
    /// The fewest seeds a claim is judged on: on fewer it is "too few seeds", never
    /// reproduced.
    #[arg(long, default_value_t = memas_launch::experiments::verdicts::DEFAULT_MIN_SEEDS)]
    pub(crate) min_seeds: usize,
    /// Judge every claim under each reading of FILE (named lists of --set overrides, e.g.
    /// launch/paper/readings.toml): a reproduction per reading in OUT/<reading>/, the runs a
    /// reading leaves the same shared, and the table claim by reading in OUT/readings.md.
    #[arg(long, value_name = "FILE")]
    pub(crate) readings: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct TrainArgs {
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Training missions.
    #[arg(long, default_value_t = 3000)]
    pub(crate) missions: u64,
    /// Recording missions of the frozen predators.
    #[arg(long, default_value_t = 500)]
    pub(crate) record_missions: u64,
    /// Run every node in one process (in-memory transport) instead of one process each.
    #[arg(long)]
    pub(crate) in_process: bool,
    /// Override any scenario key of both runs (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Output folder: predator-<k>.ckpt, opponent-data.bin, summary.json, train/, record/.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// A run folder of `memas launch` or `memas run` (or an experiment's runs/<run>/seed-<k>).
    pub(crate) run_dir: PathBuf,
    /// The mission to draw (0-based).
    #[arg(long)]
    pub(crate) mission: u64,
    /// The picture: FILE.svg, FILE.png, or FILE.html (a page that steps through the mission).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Draw each active navigator's five mine-sonar rays at its last position (each step's
    /// position in the .html page).
    #[arg(long)]
    pub(crate) sonar: bool,
}

#[derive(clap::Args)]
pub(crate) struct TopArgs {
    /// A folder of `memas launch` (live or finished).
    pub(crate) run_dir: PathBuf,
    /// Seconds between refreshes.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) every: f64,
    /// Stop after this many refreshes (default: until the run's processes have exited).
    #[arg(long)]
    pub(crate) frames: Option<u64>,
}

#[derive(clap::Args)]
pub(crate) struct ReplayArgs {
    /// A run folder with record/*.log.
    pub(crate) run_dir: PathBuf,
}

#[derive(clap::Args)]
pub(crate) struct ModelsArgs {
    /// The opponent data file (opponent-data.bin of `memas train-predators`); optional with
    /// --queries when no offline candidate is asked for (--models "").
    pub(crate) data: Option<PathBuf>,
    /// Score on query logs instead of held-out instances: the files (comma-separated, or the
    /// flag again) a run with `navigator.prediction.queries = DIR` wrote
    /// (DIR/navigator-N.queries). Online settings replay each log; candidates are trained on
    /// DATA and asked its queries.
    #[arg(long, value_delimiter = ',')]
    pub(crate) queries: Vec<PathBuf>,
    /// With --queries: score only the queries of missions from this one on (0-based; every
    /// move is still learnt from).
    #[arg(long, default_value_t = 0)]
    pub(crate) from_mission: u64,
    /// With --queries: also each online setting primed with DATA (it learns D's moves, each
    /// predator's, before the log's).
    #[arg(long)]
    pub(crate) prime: bool,
    /// Comma-separated model names.
    #[arg(long, default_value = "L1,L2,M1,M2,H1,H2,mlp")]
    pub(crate) models: String,
    /// FALCON readouts, comma-separated: q (the spec's Q readout), direct (direct code access), aram
    /// (supervised ART, the default of `navigator.prediction.readout`).
    #[arg(long, default_value = "q,aram")]
    pub(crate) readout: String,
    /// How candidates model the predators, comma-separated: pooled (one network for all, the
    /// spec's reading), apart (one per predator, the default of
    /// `navigator.prediction.opponents`).
    #[arg(long, default_value = "pooled,apart")]
    pub(crate) opponents: String,
    /// Also the online model learning the same instances in order (predict, then update),
    /// for each DECAY:VIGILANCE[:FALLBACK[:FORGET]] given, comma-separated (e.g.
    /// 0.5:0.95,1:0.95:backoff; FALLBACK aram, the default, backoff, tree or forest; FORGET
    /// none, the default, or ddm). With --queries, default 0.5:0.95:aram,0.5:0.95:tree.
    #[arg(long)]
    pub(crate) online: Option<String>,
    /// Share of each predator's instances (its last) held out of training.
    #[arg(long, default_value_t = 0.2)]
    pub(crate) holdout: f64,
    /// Train on all of DATA and measure the held-out accuracy on this file instead (e.g. D of
    /// the same seed recorded with `record_actions = "chosen"`).
    #[arg(long)]
    pub(crate) test: Option<PathBuf>,
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(clap::Args)]
pub(crate) struct PsArgs {
    /// The run folder of a `memas launch`.
    pub(crate) run_dir: PathBuf,
    /// A JSON array instead of the table.
    #[arg(long)]
    pub(crate) json: bool,
}

#[derive(clap::Args)]
pub(crate) struct LiveArgs {
    /// Scenario file (default: the shipped default scenario).
    pub(crate) config: Option<PathBuf>,
    /// Root seed (overrides the scenario's `seed`).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Missions (overrides the scenario's `missions`).
    #[arg(long)]
    pub(crate) missions: Option<u64>,
    /// Missions per reported block: the success rate per block, blocks.csv, the plot and the
    /// final line (overrides the scenario's `block`, 100; changes no result).
    #[arg(long)]
    pub(crate) block: Option<u64>,
    /// Override any scenario key: KEY=VALUE, dotted for nested tables (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) set: Vec<String>,
    /// Output folder (default runs/<command>-<UTC timestamp>/).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Write every protocol message of the run to record/<process>.log in the output folder
    /// (`memas replay` checks a run against it).
    #[arg(long)]
    pub(crate) record: bool,
    /// Continue the stopped run in RUN_DIR from its newest checkpoints, to the digest of a run
    /// never stopped (a launch only; no CONFIG, --seed, --block, --set or --out). With
    /// --missions M: extend the run, finished or not, to M missions, to the digest of a run of
    /// M missions.
    #[arg(long, value_name = "RUN_DIR")]
    pub(crate) resume: Option<PathBuf>,
    /// Replace the run already in --out (only its own files are removed).
    #[arg(long)]
    pub(crate) force: bool,
    /// Spread the run's processes over the iceoryx2 domains of HOSTS.toml, bridged by zenoh
    /// (a launch only; e.g. launch/hosts/two-local.toml).
    #[arg(long, value_name = "HOSTS.toml")]
    pub(crate) hosts: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct ClassicArgs {
    /// Field side (cells).
    #[arg(long, default_value_t = 16)]
    pub(crate) field: i32,
    #[arg(long, default_value_t = 10)]
    pub(crate) mines: usize,
    /// Navigators on the field.
    #[arg(long, default_value_t = 1)]
    pub(crate) agents: usize,
    #[arg(long, default_value_t = 3000)]
    pub(crate) trials: u32,
    /// Number of seeds.
    #[arg(long, default_value_t = 30)]
    pub(crate) seeds: u32,
    /// The first root seed; the seeds are SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Seeds run in parallel (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// TD discount γ (default 0.1 for TD-FALCON as in Table 1, 0.9 for BP-Q).
    #[arg(long)]
    pub(crate) discount: Option<f64>,
    /// Learner(s): falcon, mlp, or both as "falcon,mlp".
    #[arg(long, value_delimiter = ',', default_value = "falcon")]
    pub(crate) learner: Vec<String>,
    /// Reward scheme: delayed (terminal only) or immediate (1/(1+d) per step).
    #[arg(long, default_value = "delayed")]
    pub(crate) reward: String,
    /// Steps per trial.
    #[arg(long, default_value_t = 30)]
    pub(crate) max_steps: u32,
    /// Give navigators the AV sonar (other agents) in their state.
    #[arg(long)]
    pub(crate) av_sonar: bool,
    /// Trials per reported block.
    #[arg(long, default_value_t = 100)]
    pub(crate) block: u32,
    /// Output folder (default runs/classic-<UTC timestamp>/).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct BenchArgs {
    /// What to measure: falcon (decisions/s by F2 size, whole-trial throughput), ipc (step
    /// latency against a raw ping-pong), world (world steps/s of the rules alone against the
    /// in-process system step), opponents (the online opponent model per update and
    /// prediction against the actual model's readout), spin (the live step with a spin before
    /// blocking, `runtime.spin_us`, against none, at 2, 7 and 13 processes).
    pub(crate) what: String,
    /// Print JSON on standard output.
    #[arg(long)]
    pub(crate) json: bool,
    /// Scale the measuring time (1.0 ≈ a few seconds per point).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) time_scale: f64,
}
