//! `memas reproduce`: every figure and table of the paper from one command — the classic
//! task's learning curve (the 2008 reference of spec §8.1), Fig. 4, Fig. 5, Table 2, Fig. 6,
//! Table 3 and Fig. 7 — planned once ([`crate::experiments::plan`]: one predator set per seed for all of
//! them, the runs Table 2, Fig. 6 and Table 3 share made once), resumable, under one progress
//! bar; then `report.md` and `report.html` put the paper's claims ([`crate::experiments::claims`]) beside
//! ours.
//!
//! The folder: `OUT/classic/`, `OUT/<experiment>/` (each an experiment folder of its own,
//! which `memas experiment NAME --out OUT/NAME --predators OUT/predators` also resumes),
//! `OUT/predators/`, `OUT/claims.json`, `OUT/report.md`, `OUT/report.html`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::{json, Value};

use crate::experiments::classic::{self, ClassicConfig, LearnerConfig};
use crate::experiments::experiment::{self, Options};
use crate::files::write_atomic;
use crate::Failure;

/// The paper's experiments, in the paper's order (the classic task first).
pub const EXPERIMENTS: [&str; 7] = [
    "classic", "fig4", "fig5", "table2", "fig6", "table3", "fig7",
];

/// Options of one `memas reproduce` call.
pub struct ReproduceOptions {
    pub seeds: u64,
    pub first_seed: u64,
    pub missions: u64,
    pub train_missions: u64,
    pub record_missions: u64,
    pub in_process: bool,
    pub jobs: usize,
    pub set: Vec<String>,
    pub out: PathBuf,
    /// Only these of [`EXPERIMENTS`] (all when empty).
    pub only: Vec<String>,
    pub force: bool,
    /// The fewest seeds a claim is judged on ([`crate::experiments::verdicts::DEFAULT_MIN_SEEDS`]).
    pub min_seeds: usize,
}

/// The experiments a call runs, checked.
pub(crate) fn chosen(o: &ReproduceOptions) -> Result<Vec<&'static str>, Failure> {
    for n in &o.only {
        if !EXPERIMENTS.contains(&n.as_str()) {
            return Err(Failure::Config(format!(
                "--only: `{n}` is not one of the paper's experiments ({})",
                EXPERIMENTS.join(", ")
            )));
        }
    }
    Ok(EXPERIMENTS
        .into_iter()
        .filter(|e| o.only.is_empty() || o.only.iter().any(|n| n == e))
        .collect())
}

/// The classic task as the spec's §8.1 runs it (TD-FALCON, Table 1), `missions` trials.
fn classic_config(o: &ReproduceOptions) -> Result<ClassicConfig, Failure> {
    let seeds = u32::try_from(o.seeds)
        .map_err(|_| Failure::Config("--seeds: too many for the classic task".into()))?;
    let trials = u32::try_from(o.missions)
        .map_err(|_| Failure::Config("--missions: too many for the classic task".into()))?;
    Ok(ClassicConfig {
        field: 16,
        mines: 10,
        agents: 1,
        max_steps: 30,
        trials,
        seeds,
        first_seed: o.first_seed,
        block: 100,
        av_sonar: false,
        reward: memas_world::RewardMode::Delayed,
        learners: vec![LearnerConfig::defaults(
            memas_agents::LearnerKind::Falcon,
            None,
        )],
    })
}

/// Run (or keep, when `OUT/classic` holds a finished run of the same configuration) the
/// classic task.
pub(crate) fn run_classic(o: &ReproduceOptions, dir: &Path) -> Result<(), Failure> {
    let cfg = classic_config(o)?;
    let want = serde_json::to_value(&cfg).map_err(|e| Failure::Io(e.to_string()))?;
    if crate::files::read_json(&dir.join("summary.json")).is_some_and(|s| s["config"] == want) {
        eprintln!("classic: kept the finished run in {}", dir.display());
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| Failure::Io(format!("{}: {e}", dir.display())))?;
    classic::run_and_write(&cfg, o.jobs, dir).map_err(Failure::Io)?;
    Ok(())
}

/// The plan's experiments with their options, each in `out/<name>` with the overrides `set`
/// after the call's own; every one reads the call's predator sets (`OUT/predators`).
pub(crate) fn jobs_in(
    o: &ReproduceOptions,
    names: &[&str],
    out: &Path,
    set: &[String],
) -> Result<Vec<(experiment::Experiment, Options)>, Failure> {
    names
        .iter()
        .filter(|n| **n != "classic")
        .map(|n| {
            Ok((
                experiment::by_name(n)?,
                Options {
                    seeds: o.seeds,
                    first_seed: o.first_seed,
                    missions: o.missions,
                    jobs: o.jobs,
                    in_process: o.in_process,
                    set: o.set.iter().chain(set).cloned().collect(),
                    out: out.join(n),
                    train_missions: o.train_missions,
                    record_missions: o.record_missions,
                    predators: Some(o.out.join("predators")),
                    force: o.force,
                    make_predators: true,
                },
            ))
        })
        .collect()
}

/// Run `memas reproduce`; return the claims tested.
pub fn run(o: &ReproduceOptions) -> Result<Vec<crate::experiments::claims::Tested>, Failure> {
    let names = chosen(o)?;
    let jobs = jobs_in(o, &names, &o.out, &[])?;
    let _locks = lock_all(&o.out, &jobs)?;
    let t0 = Instant::now();
    if names.contains(&"classic") {
        run_classic(o, &o.out.join("classic"))?;
    }
    let outcome = crate::experiments::plan::run(&jobs, o.jobs, "reproduce")?;
    eprintln!(
        "reproduce: {} runs planned, {} of them shared between experiments",
        outcome.tasks,
        outcome.tasks - outcome.groups
    );
    let meta = meta(o, &outcome, t0.elapsed().as_secs_f64(), o.set.clone(), 1);
    judge(&o.out, &names, &meta)
}

/// The whole folder `out` is this command's; each experiment's too, so that no `memas
/// experiment` works in one of them meanwhile. Refused, before anything is written, when a
/// folder holds finished runs of another configuration.
pub(crate) fn lock_all(
    out: &Path,
    jobs: &[(experiment::Experiment, Options)],
) -> Result<Vec<crate::run::folder::RunFolder>, Failure> {
    let top = crate::run::folder::lock_checked(out, "--out", || {
        jobs.iter()
            .try_for_each(|(e, eo)| experiment::check_reuse(e, eo))
    })?;
    std::iter::once(Ok(top))
        .chain(
            jobs.iter()
                .map(|(_, eo)| crate::run::folder::lock(&eo.out, "--out")),
        )
        .collect()
}

/// What a report says of the call that made it.
pub(crate) fn meta(
    o: &ReproduceOptions,
    outcome: &crate::experiments::plan::Outcome,
    wall: f64,
    set: Vec<String>,
    readings: usize,
) -> crate::experiments::reproduce_report::Meta {
    crate::experiments::reproduce_report::Meta {
        seeds: o.seeds,
        missions: o.missions,
        transport: if o.in_process {
            "in-process"
        } else {
            "multi-process"
        },
        wall_s: wall,
        runs: outcome.tasks,
        shared: outcome.tasks - outcome.groups,
        set,
        min_seeds: o.min_seeds,
        readings,
    }
}

/// Test every claim of the paper against the experiments in `dir`, and write the report
/// (`report.md`, `report.html`) and `claims.json` there.
pub(crate) fn judge(
    dir: &Path,
    names: &[&str],
    meta: &crate::experiments::reproduce_report::Meta,
) -> Result<Vec<crate::experiments::claims::Tested>, Failure> {
    let claims = crate::experiments::claims::parse(crate::experiments::claims::CLAIMS)?;
    let tested = crate::experiments::claims::test(
        &claims,
        &mut crate::experiments::claims::Results::new(dir),
        meta.min_seeds,
    );
    crate::experiments::reproduce_report::write(dir, names, &tested, meta)?;
    let claims_json: Vec<Value> = tested.iter().map(claim_json).collect();
    let (counts, chance) = crate::experiments::claims::counts(&tested);
    let v = json!({
        "seeds": meta.seeds, "missions": meta.missions, "transport": meta.transport,
        "wall_s": meta.wall_s, "min_seeds": meta.min_seeds, "set": meta.set,
        "counts": {
            "counted": counts.counted, "reproduced": counts.reproduced,
            "reproduced_after_holm": counts.reproduced_after_holm,
            "inconclusive": counts.inconclusive, "not_reproduced": counts.not_reproduced,
            "differs": counts.differs, "too_few_seeds": counts.too_few_seeds,
            "no_interval": counts.no_interval, "not_run": counts.not_run,
            "same_evidence": counts.same_evidence, "alternatives": counts.alternatives,
            "judged": counts.judged,
            "expected_chance_passes_at_most": chance,
        },
        "claims": claims_json,
    });
    write_atomic(
        &dir.join("claims.json"),
        serde_json::to_string_pretty(&v)
            .expect("json serialises")
            .as_bytes(),
    )
    .map_err(|e| Failure::Io(e.to_string()))?;
    Ok(tested)
}

/// One claim tested, as `claims.json` keeps it.
fn claim_json(t: &crate::experiments::claims::Tested) -> Value {
    let finite = |x: f64| x.is_finite().then_some(x);
    let test = |x: &crate::experiments::verdicts::Test| {
        json!({"outcome": x.outcome.text(), "p": x.p, "level": x.level,
               "lo": finite(x.lo), "hi": finite(x.hi)})
    };
    json!({
        "id": t.claim.id,
        "source": t.claim.source,
        "text": t.claim.text,
        "paper": t.claim.paper,
        "tol": t.claim.tol,
        "verdict": t.verdict.text(),
        "p": t.p,
        "holm_p": t.holm_p,
        "reproduced_after_holm": t.reproduced_after_holm(),
        "counted": t.counted(),
        "same_as": t.same_as,
        "same_runs": t.same_runs,
        "counted_verdict": t.counted().then(|| t.counted_verdict.text()),
        "alternative_of": t.claim.alternative_of,
        "reading": t.claim.reading,
        "missing": t.missing,
        "ours": t.rows.iter().map(|r| json!({
            "what": r.what,
            "value": finite(r.estimate.mean),
            "se": finite(r.estimate.se),
            "df": finite(r.estimate.df),
            "n": (r.estimate.n != usize::MAX).then_some(r.estimate.n),
            "how": format!("{:?}", r.how).to_lowercase(),
            "test": test(&r.test),
            "size": r.size.as_ref().map(test),
        })).collect::<Vec<_>>(),
    })
}
