//! Pre-trained predators, opponent data and behaviour prediction end to end (issue 5): the
//! files `memas train-predators` writes, runs that read them over both transports, and the
//! clear refusal of damaged files.

use std::path::{Path, PathBuf};

use memas_tests::{memas, memas_ok, scratch, small_predator_set, summary};

/// `memas train-predators` of the small seeded set into `out`, with `extra` flags.
fn train_args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = small_predator_set(out);
    a.extend_from_slice(extra);
    a
}

fn train(out: &Path) -> std::process::Output {
    memas_ok(&train_args(out, &[]))
}

/// A small predator set (in-process, seeded), made for each test of this file.
fn predators(test: &str) -> PathBuf {
    let d = scratch(&format!("{test}-predators")).join("predators");
    train(&d);
    d
}

fn uses(p: &Path) -> Vec<String> {
    vec![
        "--set".into(),
        "predator.policy=frozen".into(),
        "--set".into(),
        format!("predator.checkpoints={}", p.display()),
        "--set".into(),
        format!(
            "navigator.prediction.data={}",
            p.join("opponent-data.bin").display()
        ),
    ]
}

#[test]
fn train_predators_writes_checkpoints_and_opponent_data() {
    let p = predators("train");
    for f in [
        "predator-0.ckpt",
        "predator-1.ckpt",
        "predator-2.ckpt",
        "opponent-data.bin",
        "summary.json",
    ] {
        assert!(p.join(f).exists(), "{f} missing");
    }
    let s = summary(&p);
    // 20 recording missions × up to 30 steps × 3 predators, one instance per decision
    let n = s["instances"].as_u64().unwrap();
    assert!((3 * 20..=3 * 20 * 30).contains(&n), "{n} instances");
    let nodes = s["predator_f2_nodes"].as_array().unwrap();
    assert!(nodes.iter().all(|k| k.as_u64().unwrap() > 0), "{nodes:?}");
    // the same recipe again is reused, not retrained
    train(&p);
    assert_eq!(summary(&p)["train"]["digest"], s["train"]["digest"]);
    // another recipe into the same folder is refused, naming the folder and what differs,
    // and nothing in it changes (runs made against these predators would be mixed)
    let before = std::fs::read(p.join("predator-0.ckpt")).unwrap();
    let o = memas(&train_args(&p, &["--set", "field.stream=\"missions\""]));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&p.display().to_string()), "{err}");
    assert!(err.contains("stream = \"missions\""), "{err}");
    assert_eq!(std::fs::read(p.join("predator-0.ckpt")).unwrap(), before);
    assert_eq!(summary(&p)["train"]["digest"], s["train"]["digest"]);
}

#[test]
fn a_predator_set_never_trains_or_records_on_the_evaluations_missions() {
    // the first mission's layout of the training, the recording and an evaluation run of the
    // same seed: three different fields
    let p = predators("streams");
    let s = summary(&p);
    let recipe = s["recipe"].as_str().unwrap();
    assert!(
        recipe.contains("stream = \"predator-set/train\""),
        "{recipe}"
    );
    assert!(
        recipe.contains("stream = \"predator-set/record\""),
        "{recipe}"
    );
    let out = scratch("streams-eval");
    let first = |dir: &Path, stream: Option<&str>| {
        let d = dir.to_str().unwrap();
        let mut args = vec!["run", "--seed", "3", "--missions", "1", "--out", d];
        let set = stream.map(|s| format!("field.stream=\"{s}\""));
        if let Some(set) = &set {
            args.extend(["--set", set]);
        }
        memas_ok(&args);
        summary(dir)["digest"].as_str().unwrap().to_string()
    };
    let eval = first(&out.join("eval"), None);
    let tr = first(&out.join("train"), Some("predator-set/train"));
    let rec = first(&out.join("record"), Some("predator-set/record"));
    assert!(eval != tr && eval != rec && tr != rec, "{eval} {tr} {rec}");
    // the evaluation's stream is the one every build before used
    assert_eq!(first(&out.join("missions"), Some("missions")), eval);
}

#[test]
fn demonstration_learning_with_partitioned_models_is_the_same_in_and_across_processes() {
    let p = predators("bd-digest");
    let d = scratch("bd-digest");
    let mut common: Vec<String> = uses(&p);
    common.extend(
        [
            "--missions",
            "80",
            "--seed",
            "5",
            "--set",
            "navigator.social=memas",
            "--set",
            "navigator.prediction.enabled=true",
            "--set",
            r#"navigator.prediction.models=[["L1","L2"],["M1","M2","mlp"],["H1","H2","actual"]]"#,
            // the other ways of this change: one network with the predator's index, and a
            // teacher that predicts for its students with its most confident model
            "--set",
            "navigator.prediction.opponents=indexed",
            "--set",
            "navigator.prediction.teacher_choice=greedy",
        ]
        .map(String::from),
    );
    let mut runs = Vec::new();
    for cmd in ["run", "launch"] {
        let out_dir = d.join(cmd);
        let mut args: Vec<String> = vec![cmd.into()];
        args.extend(common.iter().cloned());
        args.extend(["--out".into(), out_dir.display().to_string()]);
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        memas_ok(&a);
        runs.push(summary(&out_dir));
    }
    let (i, m) = (&runs[0], &runs[1]);
    assert_eq!(i["digest"], m["digest"], "in-process vs multi-process");
    let steps = i["steps"].as_u64().unwrap();
    assert_eq!(steps, m["steps"].as_u64().unwrap());
    assert!(steps >= 1000, "only {steps} steps compared");
    let agents = i["agents"].as_array().unwrap();
    let pn: u64 = agents[..3]
        .iter()
        .map(|a| a["predictions"].as_u64().unwrap())
        .sum();
    assert!(pn > 0, "no prediction was made");
    assert!(i["demos_served"].as_u64().unwrap() > 0);
    // every prediction is scored (spec §5.3 step 6), a teacher's for a student after its own
    // mission ended too — but those of the last mission, scored only at a next one: at most
    // 30 steps × 2 students (dropped unscored, as before `after_end`, they were 23–27 % here)
    for (k, a) in agents[..3].iter().enumerate() {
        let n = |key: &str| a[key].as_u64().unwrap();
        let unscored = n("predictions") - n("prediction_hits") - n("prediction_misses");
        assert!(
            unscored <= 60,
            "navigator {k}: {unscored} of {} unscored",
            n("predictions")
        );
    }
    // every navigator trained its own models and reports one confidence per model
    for (k, want) in [2usize, 3, 3].into_iter().enumerate() {
        assert_eq!(
            agents[k]["confidences"].as_array().unwrap().len(),
            want,
            "navigator {k}"
        );
    }
}

fn run_with(p: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args: Vec<String> = vec!["run".into(), "--missions".into(), "5".into()];
    args.extend(uses(p));
    args.extend(extra.iter().map(|s| s.to_string()));
    args.extend(["--out".into(), out.display().to_string()]);
    let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    memas(&a)
}

#[test]
fn a_damaged_checkpoint_or_opponent_data_is_exit_2_naming_the_file_and_writes_nothing() {
    let p = predators("damaged");
    let d = scratch("damaged");
    // a copy with a truncated checkpoint
    let bad = d.join("bad-ckpt");
    std::fs::create_dir_all(&bad).unwrap();
    for f in [
        "predator-0.ckpt",
        "predator-1.ckpt",
        "predator-2.ckpt",
        "opponent-data.bin",
    ] {
        std::fs::copy(p.join(f), bad.join(f)).unwrap();
    }
    let ck = std::fs::read(bad.join("predator-1.ckpt")).unwrap();
    std::fs::write(bad.join("predator-1.ckpt"), &ck[..ck.len() - 7]).unwrap();
    let out = d.join("out-ckpt");
    let r = run_with(&bad, &out, &[]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("predator-1.ckpt") && err.contains("truncated"),
        "{err}"
    );
    assert!(!out.exists(), "nothing may be written");
    // a flipped byte in the opponent data
    std::fs::write(bad.join("predator-1.ckpt"), &ck).unwrap();
    let mut data = std::fs::read(bad.join("opponent-data.bin")).unwrap();
    let k = data.len() - 3;
    data[k] ^= 0x40;
    std::fs::write(bad.join("opponent-data.bin"), &data).unwrap();
    let out = d.join("out-data");
    let r = run_with(
        &bad,
        &out,
        &[
            "--set",
            "navigator.prediction.enabled=true",
            "--set",
            r#"navigator.prediction.models=[["M1"]]"#,
        ],
    );
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("opponent-data.bin") && err.contains("checksum"),
        "{err}"
    );
    assert!(!out.exists(), "nothing may be written");
    // a file of another kind where a checkpoint belongs
    std::fs::copy(bad.join("opponent-data.bin"), bad.join("predator-0.ckpt")).unwrap();
    let r = run_with(&bad, &d.join("out-foreign"), &[]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("predator-0.ckpt"), "{err}");
}

#[test]
fn every_predator_experiment_gives_the_same_digest_in_and_across_processes() {
    let d = scratch("pred-experiments");
    for e in [
        "fig5",
        "table2",
        "table3",
        "fig6",
        "fig7",
        "opponents",
        "drift",
    ] {
        let mut digests = Vec::new();
        for mode in ["--in-process", ""] {
            let out = d.join(format!("{e}{mode}"));
            let mut args = vec![
                "experiment",
                e,
                "--seeds",
                "1",
                "--missions",
                "12",
                "--train-missions",
                "12",
                "--record-missions",
                "4",
                "--jobs",
                "2",
            ];
            if !mode.is_empty() {
                args.push(mode);
            }
            let o = out.display().to_string();
            args.extend(["--out", &o]);
            memas_ok(&args);
            let s = summary(&out);
            assert!(s["steps"].as_u64().unwrap() > 0);
            if e == "drift" {
                assert_eq!(s["drift"]["switch_at"], 6, "{}", s["drift"]);
                assert!(out.join("predators/seed-1001/predator-0.ckpt").exists());
            }
            digests.push((
                s["digest"].clone(),
                s["steps"].clone(),
                s["prediction_accuracy"].clone(),
            ));
        }
        assert_eq!(digests[0], digests[1], "{e}: in-process vs multi-process");
    }
}

/// `memas models` trains on the first part of each predator's instances and tests on the
/// rest, per predator: the behavioural readout with one network per predator predicts the
/// recorded moves better than the spec's Q readout pooled over the predators, and the online
/// model (trained on the same part, then predicting and learning the rest) at least as well
/// as when it stops learning.
#[test]
fn memas_models_scores_each_predator_apart_and_the_behavioural_readout_beats_the_q_readout() {
    let d = scratch("models-predators").join("predators");
    memas_ok(&[
        "train-predators",
        "--seed",
        "4",
        "--missions",
        "300",
        "--record-missions",
        "200",
        "--in-process",
        "--out",
        d.to_str().unwrap(),
    ]);
    let out = memas_ok(&[
        "models",
        d.join("opponent-data.bin").to_str().unwrap(),
        "--models",
        "H2,table",
        "--readout",
        "q,aram",
        "--opponents",
        "pooled,apart",
        "--online",
        "1:0.95",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["predators"], 3);
    assert_eq!(v["told_apart"], true);
    let rows = v["rows"].as_array().unwrap();
    // H2 under two readouts × two ways, the table candidate both ways, the online model twice
    assert_eq!(rows.len(), 4 + 2 + 2, "{v}");
    let acc = |readout: &str, opponents: &str| {
        let r = rows
            .iter()
            .find(|r| r["readout"] == readout && r["opponents"] == opponents)
            .unwrap();
        let by = r["holdout"]["by_predator"].as_array().unwrap();
        assert_eq!(by.len(), 3);
        assert!(by
            .iter()
            .all(|x| (0.0..=1.0).contains(&x.as_f64().unwrap())));
        r["holdout"]["all"].as_f64().unwrap()
    };
    let (q, aram) = (acc("q", "pooled"), acc("aram", "apart"));
    assert!(aram > q + 0.1, "ARAM apart {aram}, Q pooled {q}");
    let table = acc("table", "apart");
    assert!(table > q + 0.1, "table apart {table}, Q pooled {q}");
    let online = |mode: &str| {
        rows.iter()
            .find(|r| r["model"] == "online" && r["readout"].as_str().unwrap().starts_with(mode))
            .unwrap()["holdout"]["all"]
            .as_f64()
            .unwrap()
    };
    assert!(online("learning") >= online("frozen"));
    let _ = std::fs::remove_dir_all(d.parent().unwrap());
}

/// `memas experiment --predators DIR` with the folder `memas train-predators --out DIR` made:
/// its set is used as it is (nothing trained, nothing written into it), and what it cannot
/// serve is refused before anything runs, as are a folder that is not there and one that lacks
/// a seed's set, unless `--make-predators` asks to train it (issue 34).
#[test]
fn an_experiment_uses_the_set_train_predators_made_and_trains_only_when_asked() {
    let p = predators("experiment");
    let before = summary(&p);
    let listing = |d: &Path| {
        let mut v: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        v.sort();
        v
    };
    let files = listing(&p);
    let d = scratch("experiment-uses-set");
    // (seeds, training missions)
    let exp = |out: &Path, predators: &Path, (seeds, train): (&str, &str), extra: &[&str]| {
        let mut a = vec![
            "experiment",
            "fig5",
            "--seeds",
            seeds,
            "--seed",
            "3",
            "--missions",
            "6",
            "--train-missions",
            train,
            "--record-missions",
            "20",
            "--in-process",
            "--only",
            "bp",
            "--predators",
            predators.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        memas(&a)
    };
    let out = d.join("used");
    let o = exp(&out, &p, ("1", "60"), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // the run read the set's own checkpoints; the set is as it was
    let done = summary_of(&out.join("runs/bp/seed-3"), "done.json");
    let sc = done["scenario"].as_str().unwrap();
    let named = p.canonicalize().unwrap().display().to_string();
    assert!(sc.contains(&format!("checkpoints = {named:?}")), "{sc}");
    assert_eq!(summary(&p), before);
    assert_eq!(listing(&p), files);

    let refused = |out: &Path, o: std::process::Output, says: &str| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(says), "{err}");
        assert!(!out.exists(), "{} was made", out.display());
    };
    // one set cannot serve two seeds
    let two = d.join("two");
    let o = exp(&two, &p, ("2", "60"), &[]);
    refused(&two, o, "holds one predator set (seed 3)");
    // its recipe is not this call's
    let other = d.join("other");
    let o = exp(&other, &p, ("1", "61"), &[]);
    refused(&other, o, "--train-missions 60 --record-missions 20");
    // a folder that is not there
    let gone = d.join("gone");
    let o = exp(&gone, &d.join("no-such-folder"), ("1", "60"), &[]);
    refused(&gone, o, "no such folder");
    assert!(!d.join("no-such-folder").exists());
    // a damaged set is not trained again in place
    let damaged = d.join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    for f in [
        "summary.json",
        "predator-0.ckpt",
        "predator-2.ckpt",
        "opponent-data.bin",
    ] {
        std::fs::copy(p.join(f), damaged.join(f)).unwrap();
    }
    let o = exp(&d.join("on-damaged"), &damaged, ("1", "60"), &[]);
    refused(&d.join("on-damaged"), o, "is damaged");
    assert!(!damaged.join("predator-1.ckpt").exists());
    // an empty folder of sets is not trained into unless asked
    let sets = d.join("sets");
    std::fs::create_dir_all(&sets).unwrap();
    let o = exp(&d.join("empty"), &sets, ("1", "60"), &[]);
    refused(&d.join("empty"), o, "--make-predators");
    assert!(listing(&sets).is_empty());
    let o = exp(&d.join("made"), &sets, ("1", "60"), &["--make-predators"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(summary(&sets.join("seed-3"))["recipe"].is_string());
}

fn summary_of(dir: &Path, file: &str) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join(file)).unwrap()).unwrap()
}
