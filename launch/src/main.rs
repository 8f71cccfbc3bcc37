//! `memas`: the command-line entry point (CONTRACT.md).
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use memas_agents::LearnerKind;
use memas_launch::classic::{self, ClassicConfig, LearnerConfig};
use memas_launch::progress::Progress;
use memas_launch::{bench, output, Failure};
use memas_world::RewardMode;

#[derive(Parser)]
#[command(
    name = "memas",
    version,
    about = "MeMAS-P: memetic multi-agent demonstration learning with behaviour prediction"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// The classic minefield task in one process (spec/algorithms.md §8.1).
    Classic(ClassicArgs),
    /// The live system: one world process and one process per navigator and predator over
    /// iceoryx2.
    Launch(LiveArgs),
    /// The same scenario with the same code in one process (in-memory transport).
    Run(LiveArgs),
    /// The paper's experiments over many seeds (fig4, fig5, table2, table3, fig6, fig7), the
    /// opponent-model experiments (opponents, drift) and scaling.
    Experiment(ExperimentArgs),
    /// Pre-train the FALCON predators against conventional navigators, freeze them, and record
    /// their ⟨S, A, R⟩ instances as the opponent data D (spec §5.1).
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
    /// Stop the command running in a run folder (SIGTERM: a launch stops every process and
    /// keeps what was done), and wait until it has.
    Stop(StopArgs),
    /// Micro and macro benchmarks; JSON on standard output with --json.
    Bench(BenchArgs),
    /// The echo process of `memas bench ipc` (internal).
    #[command(hide = true)]
    BenchEcho(EchoArgs),
}

#[derive(clap::Args)]
struct RunsArgs {
    /// The folder whose run folders to list.
    #[arg(default_value = "runs")]
    dir: PathBuf,
}

#[derive(clap::Args)]
struct LogsArgs {
    /// The run folder of a `memas launch`.
    run_dir: PathBuf,
    /// One process (`world`, `navigator-0`, `predator-2`, …); default every one.
    process: Option<String>,
    /// Keep printing what the processes log until the run ends (or Ctrl-C).
    #[arg(long, short)]
    follow: bool,
}

#[derive(clap::Args)]
struct TapArgs {
    /// The run folder of a live `memas launch`.
    run_dir: PathBuf,
    /// The service, as `memas echo RUN_DIR ?` lists them (e.g. `sim/agent/0/obs`).
    service: String,
    /// Stop after this many frames (echo).
    #[arg(long)]
    count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
}

#[derive(clap::Args)]
struct StopArgs {
    /// The run folder.
    run_dir: PathBuf,
    /// How long to wait for the command to stop, in seconds.
    #[arg(long, default_value_t = 60)]
    wait: u64,
}

#[derive(clap::Args)]
struct EchoArgs {
    #[arg(long)]
    run_id: String,
    #[arg(long)]
    iox_config: PathBuf,
    #[arg(long)]
    agents: usize,
    #[arg(long)]
    index: u32,
}

fn run_echo(a: EchoArgs) -> Result<(), Failure> {
    use memas_bus::Transport;
    memas_bus::process::die_with_parent();
    let e = |e: memas_bus::BusError| Failure::Io(e.to_string());
    let cfg = memas_bus::ipc::load_run_config(&a.iox_config).map_err(e)?;
    let run = memas_bus::process::parse_run_id(&a.run_id).map_err(e)?;
    let key = memas_bus::auth::RunKey::read_from(std::io::stdin().lock()).map_err(Failure::Io)?;
    let mut node = memas_launch::bench_ipc::Echo::new(a.index, run);
    let mut t = memas_bus::ipc::IpcTransport::new(
        &cfg,
        &a.run_id,
        &format!("bench-echo-{}", a.index),
        a.agents,
        memas_bus::LoopTiming::default(),
        memas_bus::ipc::Membership::Member(key),
    )
    .map_err(e)?;
    t.run(&mut node).map_err(e)?;
    std::thread::sleep(std::time::Duration::from_millis(50));
    Ok(())
}

#[derive(clap::Args)]
struct ExperimentArgs {
    /// fig4, fig5, table2, table3, fig6, fig7, opponents, drift, scaling.
    name: String,
    #[arg(long, default_value_t = 30)]
    seeds: u64,
    /// The first root seed; the seeds are SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Missions per run (default 3000; scaling: 200).
    #[arg(long)]
    missions: Option<u64>,
    /// Scaling: the agent counts to run (comma-separated).
    #[arg(long, value_delimiter = ',')]
    agents: Vec<usize>,
    /// Runs in parallel (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run every node in one process (in-memory transport) instead of one process each.
    #[arg(long)]
    in_process: bool,
    /// Override any scenario key of every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Predator experiments: pre-training missions of each seed's predators.
    #[arg(long, default_value_t = 3000)]
    train_missions: u64,
    /// Predator experiments: recording missions of the opponent data D.
    #[arg(long, default_value_t = 500)]
    record_missions: u64,
    /// Run only these runs of the experiment (comma-separated, e.g. `conv,memas`).
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Predator experiments: folder of the per-seed predator sets (default OUT/predators);
    /// experiments with the same field and missions can share one, a set is made only once
    /// (one experiment at a time: two running at once would both make a missing set).
    #[arg(long)]
    predators: Option<PathBuf>,
    /// Output folder (default runs/experiment-<name>-<UTC timestamp>/); reuse it to resume.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Redo the finished runs in --out that were made with another configuration (without
    /// it, they are listed and nothing runs).
    #[arg(long)]
    force: bool,
}

#[derive(clap::Args)]
struct TrainArgs {
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Training missions.
    #[arg(long, default_value_t = 3000)]
    missions: u64,
    /// Recording missions of the frozen predators.
    #[arg(long, default_value_t = 500)]
    record_missions: u64,
    /// Run every node in one process (in-memory transport) instead of one process each.
    #[arg(long)]
    in_process: bool,
    /// Override any scenario key of both runs (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output folder: predator-<k>.ckpt, opponent-data.bin, summary.json, train/, record/.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// A run folder of `memas launch` or `memas run` (or an experiment's runs/<run>/seed-<k>).
    run_dir: PathBuf,
    /// The mission to draw (0-based).
    #[arg(long)]
    mission: u64,
    /// The picture: FILE.svg, FILE.png, or FILE.html (a page that steps through the mission).
    #[arg(long)]
    out: PathBuf,
    /// Draw each active navigator's five mine-sonar rays at its last position (each step's
    /// position in the .html page).
    #[arg(long)]
    sonar: bool,
}

#[derive(clap::Args)]
struct TopArgs {
    /// A folder of `memas launch` (live or finished).
    run_dir: PathBuf,
    /// Seconds between refreshes.
    #[arg(long, default_value_t = 1.0)]
    every: f64,
    /// Stop after this many refreshes (default: until the run's processes have exited).
    #[arg(long)]
    frames: Option<u64>,
}

#[derive(clap::Args)]
struct ReplayArgs {
    /// A run folder with record/*.log.
    run_dir: PathBuf,
}

#[derive(clap::Args)]
struct ModelsArgs {
    /// The opponent data file (opponent-data.bin of `memas train-predators`).
    data: PathBuf,
    /// Comma-separated model names.
    #[arg(long, default_value = "L1,L2,M1,M2,H1,H2,mlp")]
    models: String,
    /// FALCON readouts, comma-separated: q (spec §5.2), direct (direct code access), aram
    /// (supervised ART, the default of `navigator.prediction.readout`).
    #[arg(long, default_value = "q,aram")]
    readout: String,
    /// How candidates model the predators, comma-separated: pooled (one network for all, the
    /// spec's reading), apart (one per predator, the default of
    /// `navigator.prediction.opponents`).
    #[arg(long, default_value = "pooled,apart")]
    opponents: String,
    /// Also the online model learning the same instances in order (predict, then update),
    /// for each DECAY:VIGILANCE[:FALLBACK] given, comma-separated (e.g. 0.5:0.95,1:0.95:backoff;
    /// FALLBACK aram, the default, or backoff).
    #[arg(long)]
    online: Option<String>,
    /// Share of each predator's instances (its last) held out of training.
    #[arg(long, default_value_t = 0.2)]
    holdout: f64,
    /// Train on all of DATA and measure the held-out accuracy on this file instead (e.g. D of
    /// the same seed recorded with `record_actions = "chosen"`).
    #[arg(long)]
    test: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// A comma-separated flag's values, each parsed by `parse` or named in the error.
fn list<T>(flag: &str, v: &str, parse: impl Fn(&str) -> Option<T>) -> Result<Vec<T>, Failure> {
    v.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|x| {
            parse(x).ok_or_else(|| Failure::Config(format!("{flag}: `{x}` is not understood")))
        })
        .collect()
}

fn run_models(a: ModelsArgs) -> Result<(), Failure> {
    use memas_launch::models::parse_spelled;
    if !(0.0..1.0).contains(&a.holdout) {
        return Err(Failure::Config("--holdout: must be within [0, 1)".into()));
    }
    let o = memas_launch::models::Options {
        data: a.data,
        models: list("--models", &a.models, |s| Some(s.to_string()))?,
        readouts: list("--readout", &a.readout, parse_spelled)?,
        opponents: list("--opponents", &a.opponents, parse_spelled)?,
        holdout: a.holdout,
        test: a.test,
        online: list("--online", a.online.as_deref().unwrap_or(""), |s| {
            let mut it = s.split(':');
            let (d, v) = (
                it.next()?.parse::<f64>().ok()?,
                it.next()?.parse::<f64>().ok()?,
            );
            let f = it.next().map_or(Some(Default::default()), parse_spelled)?;
            (d > 0.0 && d <= 1.0 && (0.0..=1.0).contains(&v)).then_some((d, v, f))
        })?,
    };
    if o.readouts.is_empty() || o.opponents.is_empty() {
        return Err(Failure::Config(
            "--readout and --opponents need at least one value".into(),
        ));
    }
    let v = memas_launch::models::evaluate(&o)?;
    if a.json {
        println!("{v}");
    } else {
        print!("{}", memas_launch::models::table(&v));
    }
    Ok(())
}

fn run_train(a: TrainArgs) -> Result<(), Failure> {
    use memas_launch::predators;
    if a.missions == 0 || a.record_missions == 0 {
        return Err(Failure::Config(
            "--missions and --record-missions must be at least 1".into(),
        ));
    }
    memas_launch::scenario::resolve(None, &a.set)?;
    let folder = locked_out(a.out.clone(), "train-predators")?;
    let out = folder.dir().to_path_buf();
    let r = predators::Recipe {
        seed: a.seed,
        train_missions: a.missions,
        record_missions: a.record_missions,
        in_process: a.in_process,
        set: a.set.clone(),
    };
    eprintln!(
        "memas train-predators: seed {}, {} training + {} recording missions, {}; writing {}",
        a.seed,
        a.missions,
        a.record_missions,
        if a.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        out.display()
    );
    let progress = std::sync::Arc::new(Progress::new(predators::missions(&r), "train-predators"));
    let bar = progress.clone();
    let on: memas_launch::live::OnMission = std::sync::Arc::new(move |_| bar.inc(1));
    let set = predators::prepare(&out, &r, on)?;
    progress.finish();
    let s = &set.summary;
    println!(
        "predators: {} F2 nodes; captured {:.1} % of navigators at the end of training, {:.1} % while recording; {} instances in {}",
        s["predator_f2_nodes"],
        s["train"]["final_captured"].as_f64().unwrap_or(f64::NAN),
        s["record"]["final_captured"].as_f64().unwrap_or(f64::NAN),
        s["instances"],
        set.data().display()
    );
    println!("results in {}", out.display());
    Ok(())
}

fn run_scaling(a: ExperimentArgs) -> Result<(), Failure> {
    use memas_launch::scaling;
    let missions = a.missions.unwrap_or(scaling::DEFAULT_MISSIONS);
    if missions == 0 {
        return Err(Failure::Config("--missions must be at least 1".into()));
    }
    memas_launch::scenario::resolve(None, &a.set)?;
    let folder = locked_out(a.out.clone(), "experiment-scaling")?;
    let out = folder.dir().to_path_buf();
    let agents = if a.agents.is_empty() {
        scaling::DEFAULT_AGENTS.to_vec()
    } else {
        a.agents.clone()
    };
    eprintln!(
        "memas experiment scaling: {agents:?} agents × {}, {missions} missions, seed {}; writing {}",
        if a.in_process { "in-process" } else { "multi-process and in-process" },
        a.seed,
        out.display()
    );
    let s = scaling::run(&scaling::Options {
        agents,
        missions,
        seed: a.seed,
        in_process_only: a.in_process,
        set: a.set.clone(),
        out: out.clone(),
    })?;
    for r in s["rows"].as_array().into_iter().flatten() {
        println!(
            "{:>4} agents {:<13} {:>9.0} agent-steps/s  step p99 {:>8.0} µs  memory (Σ PSS) {:>7.1} MiB",
            r["agents"],
            r["transport"].as_str().unwrap_or(""),
            r["agent_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            r["step_p99_us"].as_f64().unwrap_or(f64::NAN),
            r["peak_pss_total_mib"].as_f64().unwrap_or(f64::NAN),
        );
    }
    println!("results in {}", out.display());
    Ok(())
}

fn run_experiment(a: ExperimentArgs) -> Result<(), Failure> {
    use memas_launch::experiment;
    if a.name == "scaling" {
        return run_scaling(a);
    }
    if !a.agents.is_empty() {
        return Err(Failure::Config(format!(
            "--agents: only for the scaling experiment, not {}",
            a.name
        )));
    }
    let missions = a.missions.unwrap_or(3000);
    let e = experiment::by_name(&a.name)?.only(&a.only)?;
    if a.seeds == 0 || missions == 0 {
        return Err(Failure::Config(
            "--seeds and --missions must be at least 1".into(),
        ));
    }
    seeds_fit(a.seed, a.seeds.saturating_add(experiment::SWITCH_SEED))?;
    // check the overrides once, before anything runs
    memas_launch::scenario::resolve(None, &a.set)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| output::default_out(&format!("experiment-{}", a.name)));
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!(
        "memas experiment {}: {} runs × {} seeds × {} missions, {}, {} jobs; writing {}",
        e.name,
        e.runs.len(),
        a.seeds,
        missions,
        if a.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        jobs,
        out.display()
    );
    let o = experiment::Options {
        seeds: a.seeds,
        first_seed: a.seed,
        missions,
        jobs,
        in_process: a.in_process,
        set: a.set.clone(),
        out: out.clone(),
        train_missions: a.train_missions,
        record_missions: a.record_missions,
        predators: a.predators.clone(),
        force: a.force,
    };
    // refused (changed runs listed) before anything in the folder is written
    let _folder =
        memas_launch::run_folder::lock_checked(&out, "--out", || experiment::check_reuse(&e, &o))?;
    let s = experiment::run(&e, &o)?;
    for (name, v) in s["methods"].as_object().into_iter().flatten() {
        println!(
            "{name}: final success rate {:.1} % ± {:.1}",
            v["final_success_rate"].as_f64().unwrap_or(f64::NAN),
            v["ci95"].as_f64().unwrap_or(f64::NAN)
        );
    }
    println!("digest {}", s["digest"].as_str().unwrap_or(""));
    println!("results in {}", out.display());
    Ok(())
}

#[derive(clap::Args)]
struct PsArgs {
    /// The run folder of a `memas launch`.
    run_dir: PathBuf,
    /// A JSON array instead of the table.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct LiveArgs {
    /// Scenario file (default: the shipped default scenario).
    config: Option<PathBuf>,
    /// Root seed (overrides the scenario's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Missions (overrides the scenario's `missions`).
    #[arg(long)]
    missions: Option<u64>,
    /// Override any scenario key: KEY=VALUE, dotted for nested tables (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output folder (default runs/<command>-<UTC timestamp>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write every protocol message of the run to record/<process>.log in the output folder
    /// (`memas replay` checks a run against it).
    #[arg(long)]
    record: bool,
    /// Continue the stopped run in RUN_DIR from its newest checkpoints, to the digest of a run
    /// never stopped (a launch only; no CONFIG, --seed, --missions, --set or --out).
    #[arg(long, value_name = "RUN_DIR")]
    resume: Option<PathBuf>,
    /// Replace the run already in --out (only its own files are removed).
    #[arg(long)]
    force: bool,
}

#[derive(clap::Args)]
struct ClassicArgs {
    /// Field side (cells).
    #[arg(long, default_value_t = 16)]
    field: i32,
    #[arg(long, default_value_t = 10)]
    mines: usize,
    /// Navigators on the field.
    #[arg(long, default_value_t = 1)]
    agents: usize,
    #[arg(long, default_value_t = 3000)]
    trials: u32,
    /// Number of seeds.
    #[arg(long, default_value_t = 30)]
    seeds: u32,
    /// The first root seed; the seeds are SEED, SEED+1, …
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seeds run in parallel (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// TD discount γ (default 0.1 for TD-FALCON as in Table 1, 0.9 for BP-Q).
    #[arg(long)]
    discount: Option<f64>,
    /// Learner(s): falcon, mlp, or both as "falcon,mlp".
    #[arg(long, value_delimiter = ',', default_value = "falcon")]
    learner: Vec<String>,
    /// Reward scheme: delayed (terminal only) or immediate (1/(1+d) per step).
    #[arg(long, default_value = "delayed")]
    reward: String,
    /// Steps per trial.
    #[arg(long, default_value_t = 30)]
    max_steps: u32,
    /// Give navigators the AV sonar (other agents) in their state.
    #[arg(long)]
    av_sonar: bool,
    /// Trials per reported block.
    #[arg(long, default_value_t = 100)]
    block: u32,
    /// Output folder (default runs/classic-<UTC timestamp>/).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// What to measure: falcon (decisions/s by F2 size, whole-trial throughput), ipc (step
    /// latency against a raw ping-pong), opponents (the online opponent model per update and
    /// prediction against the actual model's readout).
    what: String,
    /// Print JSON on standard output.
    #[arg(long)]
    json: bool,
    /// Scale the measuring time (1.0 ≈ a few seconds per point).
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
}

fn classic_config(a: &ClassicArgs) -> Result<ClassicConfig, Failure> {
    let mut learners = Vec::new();
    for l in &a.learner {
        let kind = LearnerKind::parse(l).ok_or_else(|| {
            Failure::Config(format!("--learner: unknown learner '{l}' (falcon, mlp)"))
        })?;
        if learners.iter().any(|x: &LearnerConfig| x.kind == kind) {
            continue;
        }
        learners.push(LearnerConfig::defaults(kind, a.discount));
    }
    let reward = match a.reward.as_str() {
        "delayed" => RewardMode::Delayed,
        "immediate" => RewardMode::Immediate,
        r => {
            return Err(Failure::Config(format!(
                "--reward: unknown scheme '{r}' (delayed, immediate)"
            )))
        }
    };
    if let Some(d) = a.discount {
        if !(0.0..=1.0).contains(&d) {
            return Err(Failure::Config(format!(
                "--discount: {d} is outside [0, 1]"
            )));
        }
    }
    if a.seeds == 0 || a.trials == 0 || a.block == 0 {
        return Err(Failure::Config(
            "--seeds, --trials and --block must be at least 1".into(),
        ));
    }
    if reward == RewardMode::Immediate {
        for l in &mut learners {
            l.td.rule = memas_agents::td::QRule::Immediate;
        }
    }
    seeds_fit(a.seed, a.seeds as u64)?;
    let cfg = ClassicConfig {
        field: a.field,
        mines: a.mines,
        agents: a.agents,
        max_steps: a.max_steps,
        trials: a.trials,
        seeds: a.seeds,
        first_seed: a.seed,
        block: a.block,
        av_sonar: a.av_sonar,
        reward,
        learners,
    };
    let task = classic::task_of(&cfg);
    task.validate().map_err(|e| {
        let flag = match e.key.as_str() {
            "field.width" | "field.height" => "--field",
            "field.mines" => "--mines",
            "navigators" => "--agents",
            "max_steps" => "--max-steps",
            k => k,
        };
        Failure::Config(format!("{flag}: {}", e.message))
    })?;
    Ok(cfg)
}

fn run_classic(a: ClassicArgs) -> Result<(), Failure> {
    let cfg = classic_config(&a)?;
    let folder = locked_out(a.out.clone(), "classic")?;
    let dir = folder.dir().to_path_buf();
    eprintln!("memas classic: writing {}", dir.display());
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let total = cfg.trials as u64 * cfg.seeds as u64 * cfg.learners.len() as u64;
    let progress = Progress::new(total, "classic");
    let t0 = Instant::now();
    let rs = classic::run_all(&cfg, jobs, &progress);
    progress.finish();
    let summary =
        classic::write_outputs(&dir, &cfg, &rs, classic::since(t0)).map_err(Failure::Io)?;
    for (name, v) in summary["learners"].as_object().into_iter().flatten() {
        println!(
            "{name}: final success rate {:.1} % ± {:.1} (95 % CI over {} seeds), {:.0} codes",
            v["final_success_rate"].as_f64().unwrap_or(f64::NAN),
            v["ci95"].as_f64().unwrap_or(f64::NAN),
            cfg.seeds,
            v["f2_nodes"].as_f64().unwrap_or(f64::NAN),
        );
    }
    println!("digest {}", summary["digest"].as_str().unwrap_or(""));
    println!("results in {}", dir.display());
    Ok(())
}

/// `--seed S` with `span` seeds after it (the seeds S, S+1, …, and an experiment's switch sets
/// at S + 1000 + k) must stay within u64.
fn seeds_fit(first: u64, span: u64) -> Result<(), Failure> {
    match first.checked_add(span) {
        Some(_) => Ok(()),
        None => Err(Failure::Config(format!(
            "--seed {first}: the seeds from it ({span} after it, with the switch sets' S + 1000) \
             would pass {}",
            u64::MAX
        ))),
    }
}

/// The `--out` folder of a command that decides itself what of an earlier run to redo (an
/// experiment, a predator set, the classic task): created and locked while the command runs.
fn locked_out(
    out: Option<PathBuf>,
    command: &str,
) -> Result<memas_launch::run_folder::RunFolder, Failure> {
    let dir = out.unwrap_or_else(|| output::default_out(command));
    memas_launch::run_folder::lock(&dir, "--out")
}

fn run_live(a: LiveArgs, multi_process: bool) -> Result<(), Failure> {
    memas_launch::live_cmd::run(
        memas_launch::live_cmd::LiveOptions {
            config: a.config,
            seed: a.seed,
            missions: a.missions,
            set: a.set,
            out: a.out,
            record: a.record,
            resume: a.resume,
            force: a.force,
        },
        multi_process,
    )
}

fn run_replay(dir: &std::path::Path) -> Result<(), Failure> {
    let r = memas_launch::replay::replay(dir)?;
    for t in &r.truncated {
        println!(
            "{}.log: truncated tail recovered: {} frames kept, {} bytes dropped ({})",
            t.node, t.frames_kept, t.dropped_bytes, t.why
        );
    }
    println!(
        "replayed {} missions: {} frames compared on {} services of {} processes",
        r.missions, r.frames, r.streams, r.logs
    );
    for m in &r.metrics {
        println!(
            "{} from the log: {} ({} summary.json)",
            m.name,
            m.from_log,
            if m.equal { "equals" } else { "DIFFERS from" }
        );
    }
    match &r.digest {
        (d, Some(s)) if r.truncated.is_empty() => println!(
            "digest of the replay {d}: {} summary.json",
            if d == s { "equals" } else { "DIFFERS from" }
        ),
        (d, Some(_)) => println!("digest of the replay {d} (not compared: a log was truncated)"),
        (d, None) => println!(
            "digest of the replay {d} (no summary.json: the run stopped early, each log is \
             compared up to where it ends)"
        ),
    }
    if let Some(m) = &r.mismatch {
        return Err(Failure::Mismatch(format!("first mismatch: {m}")));
    }
    if !r.identical() {
        return Err(Failure::Mismatch(
            "messages identical, but the metrics differ from summary.json".into(),
        ));
    }
    println!(
        "identical{}",
        if r.truncated.is_empty() && r.finished {
            ""
        } else {
            " (up to where the logs end)"
        }
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Launch(a) => run_live(a, true),
        Cmd::Run(a) => run_live(a, false),
        Cmd::Experiment(a) => run_experiment(a),
        Cmd::TrainPredators(a) => run_train(a),
        Cmd::Models(a) => run_models(a),
        Cmd::Render(a) => {
            memas_launch::render::render(&a.run_dir, a.mission, &a.out, a.sonar).map(|o| {
                println!("mission {}: {o}; wrote {}", a.mission, a.out.display());
            })
        }
        Cmd::Replay(a) => run_replay(&a.run_dir),
        Cmd::Top(a) => {
            if !(a.every.is_finite() && a.every > 0.0) {
                Err(Failure::Config(format!(
                    "--every {}: a positive number of seconds",
                    a.every
                )))
            } else {
                memas_launch::top::top(&a.run_dir, Duration::from_secs_f64(a.every), a.frames)
            }
        }
        Cmd::Ps(a) => memas_launch::ps::rows(&a.run_dir).map(|rows| {
            if a.json {
                println!("{}", serde_json::Value::Array(rows));
            } else {
                memas_launch::ps::print(&a.run_dir, &rows);
            }
        }),
        Cmd::Runs(a) => memas_launch::runs_cmd::runs(&a.dir),
        Cmd::Logs(a) => memas_launch::runs_cmd::logs(&a.run_dir, a.process.as_deref(), a.follow),
        Cmd::Echo(a) => memas_launch::tap::echo(&a.run_dir, &a.service, a.count, a.seconds),
        Cmd::Hz(a) => memas_launch::tap::hz(&a.run_dir, &a.service, a.seconds),
        Cmd::Stop(a) => memas_launch::runs_cmd::stop(&a.run_dir, Duration::from_secs(a.wait)),
        Cmd::Classic(a) => run_classic(a),
        Cmd::Bench(b) => bench::run(&b.what, b.json, b.time_scale),
        Cmd::BenchEcho(a) => run_echo(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// The command-line reference (docs/cli.md): every subcommand's full help, as `memas help
/// SUB` prints it, generated from the flag definitions above so that it cannot drift.
#[cfg(test)]
fn cli_reference() -> String {
    use clap::CommandFactory;
    let mut cli = Cli::command().term_width(100);
    let mut out = String::from(
        "# The `memas` command line\n\n\
         Generated from the flag definitions (`launch/src/main.rs`) by the test \
         `the_cli_reference_is_the_one_the_flags_give`; `MEMAS_BLESS=1 cargo test -p \
         memas-launch --bin memas` writes it again after a change.\n\n",
    );
    out.push_str("```text\n");
    out.push_str(&cli.render_long_help().to_string());
    out.push_str("```\n");
    let subs: Vec<clap::Command> = cli
        .get_subcommands()
        .filter(|s| !s.is_hide_set())
        .cloned()
        .collect();
    for s in subs {
        let name = s.get_name().to_string();
        out.push_str(&format!("\n## memas {name}\n\n```text\n"));
        let help = s
            .bin_name(format!("memas {name}"))
            .render_long_help()
            .to_string();
        out.push_str(help.trim_end());
        out.push_str("\n```\n");
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_cli_reference_is_the_one_the_flags_give() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md");
        let want = super::cli_reference();
        if std::env::var_os("MEMAS_BLESS").is_some() {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            have == want,
            "docs/cli.md is not the reference the flags give: run `MEMAS_BLESS=1 cargo test -p \
             memas-launch --bin memas` and commit it"
        );
    }
}
