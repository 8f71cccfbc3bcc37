//! What each subcommand does with its flags: check them, turn them into the library's
//! options, run, and print the outcome. The work itself is in the `memas_launch` library.

use std::path::PathBuf;

use memas_agents::LearnerKind;
use memas_launch::experiments::classic::{self, ClassicConfig, LearnerConfig};
use memas_launch::report::progress::Progress;
use memas_launch::{files, Failure};
use memas_world::RewardMode;

use crate::cli::*;

pub(crate) fn run_echo(a: EchoArgs) -> Result<(), Failure> {
    use memas_bus::Transport;
    memas_bus::process::die_with_parent();
    let e = |e: memas_bus::BusError| Failure::Io(e.to_string());
    if let Some(dir) = &a.os_floor {
        return memas_bus::ipc_bare::os::echo(dir).map_err(e);
    }
    if a.pipe_floor {
        return memas_bus::ipc_bare::os::pipe_echo().map_err(e);
    }
    // clap requires both without --os-floor or --pipe-floor
    let (Some(run_id), Some(iox)) = (&a.run_id, &a.iox_config) else {
        return Err(Failure::Config(
            "bench-echo needs --run-id and --iox-config (or --os-floor, --pipe-floor)".into(),
        ));
    };
    let cfg = memas_bus::ipc::load_run_config(iox).map_err(e)?;
    if a.bare {
        return memas_bus::ipc_bare::echo(&cfg, run_id).map_err(e);
    }
    let run = memas_bus::process::parse_run_id(run_id).map_err(e)?;
    let key = memas_bus::auth::RunKey::read_from(std::io::stdin().lock()).map_err(Failure::Io)?;
    let mut node = memas_launch::bench::ipc::Echo::new(a.index, run);
    let mut t = memas_bus::ipc::IpcTransport::new(
        &cfg,
        run_id,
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

pub(crate) fn list<T>(
    flag: &str,
    v: &str,
    parse: impl Fn(&str) -> Option<T>,
) -> Result<Vec<T>, Failure> {
    v.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|x| {
            parse(x).ok_or_else(|| Failure::Config(format!("{flag}: `{x}` is not understood")))
        })
        .collect()
}

pub(crate) fn run_models(a: ModelsArgs) -> Result<(), Failure> {
    use memas_launch::experiments::models::parse_spelled;
    if !(0.0..1.0).contains(&a.holdout) {
        return Err(Failure::Config("--holdout: must be within [0, 1)".into()));
    }
    let default_online = if a.queries.is_empty() {
        ""
    } else {
        "0.5:0.95:aram,0.5:0.95:tree"
    };
    let online = list(
        "--online",
        a.online.as_deref().unwrap_or(default_online),
        |s| {
            let mut it = s.split(':');
            let (d, v) = (
                it.next()?.parse::<f64>().ok()?,
                it.next()?.parse::<f64>().ok()?,
            );
            let f = it.next().map_or(Some(Default::default()), parse_spelled)?;
            let forget = it.next().map_or(Some(Default::default()), parse_spelled)?;
            (d > 0.0 && d <= 1.0 && (0.0..=1.0).contains(&v) && it.next().is_none())
                .then_some((d, v, f, forget))
        },
    )?;
    let models = list("--models", &a.models, |s| Some(s.to_string()))?;
    let readouts = list("--readout", &a.readout, parse_spelled)?;
    let opponents = list("--opponents", &a.opponents, parse_spelled)?;
    if readouts.is_empty() || opponents.is_empty() {
        return Err(Failure::Config(
            "--readout and --opponents need at least one value".into(),
        ));
    }
    if !a.queries.is_empty() {
        use memas_launch::experiments::queries;
        let o = queries::Options {
            logs: a.queries,
            data: a.data,
            models,
            readouts,
            opponents,
            online,
            from_mission: a.from_mission,
            prime: a.prime,
        };
        let v = queries::evaluate(&o)?;
        if a.json {
            println!("{v}");
        } else {
            print!("{}", queries::table(&v));
        }
        return Ok(());
    }
    let Some(data) = a.data else {
        return Err(Failure::Config(
            "memas models: give DATA (opponent-data.bin), or --queries FILE".into(),
        ));
    };
    let o = memas_launch::experiments::models::Options {
        data,
        models,
        readouts,
        opponents,
        holdout: a.holdout,
        test: a.test,
        online,
    };
    let v = memas_launch::experiments::models::evaluate(&o)?;
    if a.json {
        println!("{v}");
    } else {
        print!("{}", memas_launch::experiments::models::table(&v));
    }
    Ok(())
}

pub(crate) fn run_train(a: TrainArgs) -> Result<(), Failure> {
    memas_launch::signals::interrupted();
    use memas_launch::experiments::predators;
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
    let on: memas_launch::run::end::OnMission = std::sync::Arc::new(move |_| bar.inc(1));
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

pub(crate) fn run_scaling(a: ExperimentArgs) -> Result<(), Failure> {
    use memas_launch::experiments::scaling;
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

pub(crate) fn run_experiment(a: ExperimentArgs) -> Result<(), Failure> {
    // Ctrl-C from the first moment: a clean stop, never the default death
    memas_launch::signals::interrupted();
    use memas_launch::experiments::experiment;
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
    let mut set = a.set.clone();
    set.extend(a.block.map(|b| format!("block={b}")));
    // check the overrides once, before anything runs
    memas_launch::scenario::resolve(None, &set)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| files::default_out(&format!("experiment-{}", a.name)));
    let jobs = jobs_or_cores(a.jobs);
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
        set,
        out: out.clone(),
        train_missions: a.train_missions,
        record_missions: a.record_missions,
        predators: a.predators.clone(),
        force: a.force,
        make_predators: a.make_predators,
    };
    // refused (changed runs listed) before anything in the folder is written
    let _folder =
        memas_launch::run::folder::lock_checked(&out, "--out", || experiment::check_reuse(&e, &o))?;
    let s = memas_launch::experiments::plan::experiment(&e, o)?;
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

pub(crate) fn run_reproduce(a: ReproduceArgs) -> Result<(), Failure> {
    // Ctrl-C from the first moment: a clean stop, never the default death
    memas_launch::signals::interrupted();
    use memas_launch::experiments::reproduce::{self, ReproduceOptions};
    if a.seeds == 0 || a.missions == 0 {
        return Err(Failure::Config(
            "--seeds and --missions must be at least 1".into(),
        ));
    }
    seeds_fit(a.seed, a.seeds)?;
    memas_launch::scenario::resolve(None, &a.set)?;
    let jobs = jobs_or_cores(a.jobs);
    eprintln!(
        "memas reproduce: {} seeds × {} missions, {}, {jobs} jobs; writing {}",
        a.seeds,
        a.missions,
        if a.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        a.out.display()
    );
    let o = ReproduceOptions {
        seeds: a.seeds,
        first_seed: a.seed,
        missions: a.missions,
        train_missions: a.train_missions,
        record_missions: a.record_missions,
        in_process: a.in_process,
        jobs,
        set: a.set,
        out: a.out.clone(),
        only: a.only,
        force: a.force,
        min_seeds: a.min_seeds,
    };
    if let Some(file) = &a.readings {
        let text = std::fs::read_to_string(file)
            .map_err(|e| Failure::Config(format!("--readings {}: {e}", file.display())))?;
        let readings =
            memas_launch::experiments::readings::parse(&file.display().to_string(), &text)?;
        let all = memas_launch::experiments::readings::run(&o, &readings)?;
        for (r, tested) in readings.iter().zip(&all) {
            let (c, _) = memas_launch::experiments::claims::counts(tested);
            println!(
                "{}: {} of {} counted claims reproduced",
                r.name, c.reproduced, c.counted
            );
        }
        println!("table in {}", a.out.join("readings.md").display());
        return Ok(());
    }
    let tested = reproduce::run(&o)?;
    for t in &tested {
        let note = match (&t.same_as, &t.claim.alternative_of) {
            (Some(first), _) => format!(" (the same runs as {first}; not counted)"),
            (_, Some(of)) => format!(" (another reading of {of}; not counted)"),
            _ => String::new(),
        };
        println!("{}: {}{note}", t.claim.id, t.verdict.text());
    }
    println!("report in {}", a.out.join("report.md").display());
    Ok(())
}

pub(crate) fn classic_config(a: &ClassicArgs) -> Result<ClassicConfig, Failure> {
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

pub(crate) fn run_classic(a: ClassicArgs) -> Result<(), Failure> {
    let cfg = classic_config(&a)?;
    let folder = locked_out(a.out.clone(), "classic")?;
    let dir = folder.dir().to_path_buf();
    eprintln!("memas classic: writing {}", dir.display());
    let jobs = jobs_or_cores(a.jobs);
    let summary = classic::run_and_write(&cfg, jobs, &dir).map_err(Failure::Io)?;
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
/// `--jobs`, or as many as the machine has cores.
fn jobs_or_cores(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

pub(crate) fn seeds_fit(first: u64, span: u64) -> Result<(), Failure> {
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
pub(crate) fn locked_out(
    out: Option<PathBuf>,
    command: &str,
) -> Result<memas_launch::run::folder::RunFolder, Failure> {
    let dir = out.unwrap_or_else(|| files::default_out(command));
    memas_launch::run::folder::lock(&dir, "--out")
}

pub(crate) fn run_live(a: LiveArgs, multi_process: bool) -> Result<(), Failure> {
    memas_launch::run::command::run(
        memas_launch::run::command::LiveOptions {
            config: a.config,
            seed: a.seed,
            missions: a.missions,
            block: a.block,
            set: a.set,
            out: a.out,
            record: a.record,
            resume: a.resume,
            force: a.force,
            hosts: a.hosts,
        },
        multi_process,
    )
}

pub(crate) fn run_replay(dir: &std::path::Path) -> Result<(), Failure> {
    let r = memas_launch::inspect::replay::replay(dir)?;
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
