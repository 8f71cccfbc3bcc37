//! Scenario files (`launch/scenarios/*.toml`): strict parsing (an unknown key is an error
//! naming it), `--set KEY=VALUE` overrides, and the resolved file every process reads.

use std::collections::BTreeMap;
use std::path::Path;

use memas_agents::scenario::{NavigatorSpec, PredatorSpec};
use memas_world::scenario::{FieldSpec, RuntimeSpec, WorldScenario};
use serde::{Deserialize, Serialize};

pub use crate::external::ExternalSpec;
use crate::Failure;

/// What the launcher does when an agent process dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CrashPolicy {
    /// Stop every process and exit 3, naming the dead one.
    #[default]
    Stop,
    /// Stop every process and start them all again from the last complete set of
    /// checkpoints (`runtime.checkpoint_every`), at most `max_restarts` times; the run's
    /// results and digest are those of a run without the crash.
    Restart,
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub name: String,
    #[serde(with = "memas_bus::seed")]
    pub seed: u64,
    pub missions: u64,
    pub navigators: usize,
    pub predators: usize,
    pub snapshot_in_obs: bool,
    pub on_agent_crash: CrashPolicy,
    /// Restarts allowed with `on_agent_crash = "restart"` before the run stops with exit 3.
    pub max_restarts: u32,
    pub field: FieldSpec,
    pub runtime: RuntimeSpec,
    pub navigator: NavigatorSpec,
    pub predator: PredatorSpec,
    /// Commands outside MeMAS-P that take agents' places (docs/python.md).
    #[serde(skip_serializing_if = "ExternalSpec::is_empty")]
    pub external: ExternalSpec,
}

impl Default for Scenario {
    fn default() -> Self {
        let w = WorldScenario::default();
        Scenario {
            name: "default".into(),
            seed: w.seed,
            missions: w.missions,
            navigators: w.navigators,
            predators: w.predators,
            snapshot_in_obs: false,
            on_agent_crash: CrashPolicy::Stop,
            max_restarts: 3,
            field: w.field,
            runtime: w.runtime,
            navigator: NavigatorSpec::default(),
            predator: PredatorSpec::default(),
            external: ExternalSpec::default(),
        }
    }
}

/// The shipped default scenario.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/default.toml");

fn parse_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.into()),
    }
}

/// A TOML error as `origin:line:column: key: message`, the key the dotted path of the table
/// header above the line and the key on it.
fn located(origin: &str, text: &str, e: &toml::de::Error) -> String {
    let Some(span) = e.span() else {
        return format!("{origin}: {}", e.message());
    };
    let before = &text[..span.start.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    let this_line = text.lines().nth(line - 1).unwrap_or("");
    let table = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && l.ends_with(']'))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let key = this_line
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['));
    let path = match (table, key) {
        (Some(t), Some(k)) => format!(" `{t}.{k}`:"),
        (None, Some(k)) => format!(" `{k}`:"),
        _ => String::new(),
    };
    format!("{origin}:{line}:{col}:{path} {}", e.message().trim())
}

/// Load `path` (or the default), apply `overrides` (`KEY=VALUE`, dotted keys), check it.
pub fn resolve(path: Option<&Path>, overrides: &[String]) -> Result<Scenario, Failure> {
    let (text, origin) = match path {
        Some(p) if p.is_dir() => {
            let hint = if p.join("config").join("scenario.toml").is_file() {
                format!("; it holds a run: `--resume {}` continues it", p.display())
            } else {
                String::new()
            };
            return Err(Failure::Config(format!(
                "{}: a folder, not a scenario file (a .toml like launch/scenarios/default.toml){hint}",
                p.display()
            )));
        }
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| Failure::Config(format!("{}: {e}", p.display())))?,
            p.display().to_string(),
        ),
        None => (DEFAULT_SCENARIO.to_string(), "default scenario".to_string()),
    };
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Failure::Config(located(&origin, &text, &e)))?;
    if let Err(e) = toml::from_str::<Scenario>(&text) {
        // the file's own error, with its line, column and key (the table merged with the
        // overrides below no longer knows where a value came from)
        return Err(Failure::Config(located(&origin, &text, &e)));
    }
    // every key the schema knows, to name an unknown --set key before anything else
    let mut known: toml::Table = toml::to_string(&Scenario::default())
        .expect("defaults serialise")
        .parse()
        .expect("defaults parse");
    // a table the resolved file leaves out while it is empty
    known.insert(
        "external".into(),
        toml::Value::try_from(ExternalSpec::default()).expect("defaults serialise"),
    );
    // apply the overrides one by one, so that a value of the wrong type or an unknown
    // variant is reported with the key that brought it
    let base_ok = toml::Value::Table(table.clone())
        .try_into::<Scenario>()
        .is_ok();
    for o in overrides {
        apply_override(&mut table, &known, o)?;
        if base_ok {
            if let Err(e) = toml::Value::Table(table.clone()).try_into::<Scenario>() {
                let key = o.split_once('=').map_or(o.as_str(), |(k, _)| k.trim());
                return Err(Failure::Config(format!(
                    "--set {o}: `{key}`: {}",
                    e.message()
                )));
            }
        }
    }
    let sc: Scenario = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| Failure::Config(format!("{origin}: {}", e.message())))?;
    sc.world()
        .validate()
        .map_err(|e| Failure::Config(format!("{}: {}", e.key, e.message)))?;
    let mut sc = sc;
    sc.external.validate(sc.navigators, sc.predators)?;
    if !sc.external.is_empty() {
        // an external agent is given the field with each observation
        sc.snapshot_in_obs = true;
    }
    if sc.navigator.prediction.enabled {
        // behaviour prediction reads the world's snapshot (spec §5.2)
        sc.snapshot_in_obs = true;
    }
    sc.navigator
        .prediction
        .validate(sc.navigators)
        .map_err(|(k, m)| Failure::Config(format!("{k}: {m}")))?;
    if sc.navigator.social == memas_agents::scenario::Social::Ptl
        && sc.field.max_steps > memas_bus::topic::PTL_MAX_STEPS
    {
        return Err(Failure::Config(format!(
            "field.max_steps: at most {} with navigator.social = \"ptl\" (its per-connection \
             queue holds one mission's tuples), not {}",
            memas_bus::topic::PTL_MAX_STEPS,
            sc.field.max_steps
        )));
    }
    if !(0.0..=1.0).contains(&sc.navigator.variation_prob) {
        return Err(Failure::Config(
            "navigator.variation_prob: must be within [0, 1]".into(),
        ));
    }
    Ok(sc)
}

/// Check the files a scenario reads (predator checkpoints, opponent data) before anything is
/// written: a missing, truncated, corrupt or foreign file is a config error naming the key and
/// the file.
pub fn check_files(sc: &Scenario) -> Result<(), Failure> {
    use memas_agents::scenario::PredatorPolicy;
    use memas_agents::store;
    let p = &sc.navigator.prediction;
    let need = p.needs(0..sc.navigators);
    if sc.predator.policy == PredatorPolicy::Learn && sc.predator.checkpoints.is_empty() {
        return Err(Failure::Config(
            "predator.checkpoints: learning predators need a folder to save their checkpoints in"
                .into(),
        ));
    }
    if !sc.predator.record.is_empty() && sc.predator.policy != PredatorPolicy::Frozen {
        return Err(Failure::Config(
            "predator.record: only frozen predators record their instances".into(),
        ));
    }
    if sc.predator.policy == PredatorPolicy::Frozen || need.checkpoints {
        if sc.predator.checkpoints.is_empty() {
            return Err(Failure::Config(
                "predator.checkpoints: needed by frozen predators and the `actual` model".into(),
            ));
        }
        store::load_predators(Path::new(&sc.predator.checkpoints), sc.predators)
            .map_err(|e| Failure::Config(format!("predator.checkpoints: {e}")))?;
    }
    if sc.predator.switch_at > 0 {
        if sc.predator.policy != PredatorPolicy::Frozen {
            return Err(Failure::Config(
                "predator.switch_at: only frozen predators switch to another policy".into(),
            ));
        }
        store::load_predators(Path::new(&sc.predator.switch_to), sc.predators)
            .map_err(|e| Failure::Config(format!("predator.switch_to: {e}")))?;
    }
    if sc.predator.keep_learning && sc.predator.policy != PredatorPolicy::Frozen {
        return Err(Failure::Config(
            "predator.keep_learning: only pre-trained (frozen) predators go on learning".into(),
        ));
    }
    if sc.predator.keep_learning && !sc.predator.record.is_empty() {
        return Err(Failure::Config(
            "predator.keep_learning: a learning predator records nothing (predator.record)".into(),
        ));
    }
    if need.data {
        let d = store::load_opponent_data(p.data_path().map_err(Failure::Config)?)
            .map_err(|e| Failure::Config(format!("navigator.prediction.data: {e}")))?;
        d.segments(p.opponents, sc.predators, &p.data)
            .map_err(Failure::Config)?;
    }
    Ok(())
}

/// Keys whose *default* changed after runs were stored: `(path of tables, key, the value a
/// stored scenario without the key ran with)`. A stored file that lacks one of them is read with that
/// value, not today's default, so an old run never passes for a new one.
const CHANGED_DEFAULTS: &[(&[&str], &str, &str)] = &[
    // meme variation hands the step to the student's own choice (was spec §4's uniform draw)
    (&["navigator"], "variation", "uniform"),
    // a prediction scores whether the navigator survived (was spec §9 #2's predicted cell)
    (&["navigator", "prediction"], "score", "cell"),
    // FALCON candidates read behaviour as supervised ART (was spec §5.2's Q readout) and
    // model each predator apart (was one network for all, the spec's reading of §5.1)
    (&["navigator", "prediction"], "readout", "q"),
    (&["navigator", "prediction"], "opponents", "pooled"),
    // a teacher's predictions for a student after its own mission ended are scored (were
    // dropped unscored)
    (&["navigator", "prediction"], "after_end", "drop"),
];

/// Parse a resolved scenario file written by this or an earlier build: keys added since take
/// their defaults, but a key of [`CHANGED_DEFAULTS`] that the file lacks takes the value the
/// stored run had.
pub fn parse_stored(stored: &str) -> Result<Scenario, toml::de::Error> {
    let mut table = stored.parse::<toml::Table>()?;
    for (path, key, was) in CHANGED_DEFAULTS {
        let mut t = Some(&mut table);
        for section in *path {
            t = match t.and_then(|t| t.get_mut(*section)) {
                Some(toml::Value::Table(inner)) => Some(inner),
                _ => None,
            };
        }
        if let Some(t) = t {
            t.entry(*key)
                .or_insert_with(|| toml::Value::String((*was).into()));
        }
    }
    Scenario::deserialize(table)
}

/// Is `stored` (see [`parse_stored`]) the same scenario as `sc`? Settings that cannot change
/// the run are ignored (meme variation without MeMAS, the score without prediction, the
/// processes' waits and cadences), and so is the scenario's `name` (a label): a finished run
/// is reused when only those differ.
pub fn same_scenario(stored: &str, sc: &Scenario) -> bool {
    match parse_stored(stored) {
        Ok(mut old) => {
            old.name.clone_from(&sc.name);
            old.without_inert_settings() == sc.clone().without_inert_settings()
        }
        Err(_) => false,
    }
}

/// The keys in which `stored` and `sc` differ, as `key: old → new` (at most `max`, then
/// "…"); the scenario's `name` is a label and not compared.
pub fn differences(stored: &str, sc: &Scenario, max: usize) -> Vec<String> {
    fn flat(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flat(&key, v, out);
                }
            }
            v => {
                out.insert(prefix.to_string(), v.to_string());
            }
        }
    }
    let table = |text: &str| {
        let mut out = BTreeMap::new();
        if let Ok(t) = text.parse::<toml::Table>() {
            flat("", &toml::Value::Table(t), &mut out);
        }
        out.remove("name");
        out
    };
    let (old, new) = (table(stored), table(&sc.to_toml()));
    let none = "(none)".to_string();
    let mut d: Vec<String> = old
        .keys()
        .chain(new.keys())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|k| old.get(*k) != new.get(*k))
        .map(|k| {
            format!(
                "{k}: {} → {}",
                old.get(k).unwrap_or(&none),
                new.get(k).unwrap_or(&none)
            )
        })
        .collect();
    if d.len() > max {
        d.truncate(max);
        d.push("…".into());
    }
    d
}

/// What makes two scenarios the same run: the resolved scenario without its label (`name`)
/// and without the settings that do not change the result (as [`same_scenario`] compares).
pub fn identity(sc: &Scenario) -> String {
    let mut s = sc.clone().without_inert_settings();
    s.name = String::new();
    s.to_toml()
}

impl Scenario {
    /// The scenario with the settings that have no effect on this run's result reset to their
    /// defaults: the navigator's ([`NavigatorSpec::without_inert_settings`]) and the runtime's
    /// waits, cadences and checkpoints — but not `runtime.measure_steps`, which adds the step
    /// times to what the run reports.
    fn without_inert_settings(mut self) -> Scenario {
        self.navigator = self.navigator.without_inert_settings();
        self.runtime = RuntimeSpec {
            measure_steps: self.runtime.measure_steps,
            ..RuntimeSpec::default()
        };
        self
    }

    /// The resolved file every process of the run reads.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("scenario serialises")
    }

    /// The world's view, parsed from the resolved file exactly as the world process does.
    pub fn world(&self) -> WorldScenario {
        toml::from_str(&self.to_toml()).expect("resolved scenario parses")
    }

    /// The agents' view, likewise.
    pub fn agents_view(&self) -> memas_agents::scenario::AgentScenario {
        toml::from_str(&self.to_toml()).expect("resolved scenario parses")
    }

    pub fn agents(&self) -> usize {
        self.navigators + self.predators
    }
}

/// Apply one `--set KEY=VALUE` to `table`; `known` is the schema's every key.
fn apply_override(table: &mut toml::Table, known: &toml::Table, o: &str) -> Result<(), Failure> {
    let (key, raw) = o
        .split_once('=')
        .ok_or_else(|| Failure::Config(format!("--set {o}: expected KEY=VALUE")))?;
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut k = known;
    for (d, p) in parts.iter().enumerate() {
        match k.get(*p) {
            Some(toml::Value::Table(t)) if d + 1 < parts.len() => k = t,
            Some(v) if d + 1 == parts.len() && !v.is_table() => {}
            _ => {
                return Err(Failure::Config(format!(
                    "--set {key}: unknown key `{key}`{}",
                    suggestion(known, key.trim())
                        .map_or(String::new(), |k| format!("; did you mean `{k}`?"))
                )))
            }
        }
    }
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| Failure::Config(format!("--set {key}: `{p}` is not a table")))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), parse_value(raw.trim()));
    Ok(())
}

/// The known key nearest to `key` (every dotted key of `known`), if it is near enough to be
/// a slip: at most two edits, and fewer than the key's length.
fn suggestion(known: &toml::Table, key: &str) -> Option<String> {
    fn keys(prefix: &str, t: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let full = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(inner) => keys(&full, inner, out),
                _ => out.push(full),
            }
        }
    }
    // Levenshtein distance over characters
    fn distance(a: &str, b: &str) -> usize {
        let b: Vec<char> = b.chars().collect();
        let mut row: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.chars().enumerate() {
            let mut prev = row[0];
            row[0] = i + 1;
            for (j, cb) in b.iter().enumerate() {
                let here = row[j + 1];
                row[j + 1] = (prev + (ca != *cb) as usize).min(row[j] + 1).min(here + 1);
                prev = here;
            }
        }
        row[b.len()]
    }
    let mut all = Vec::new();
    keys("", known, &mut all);
    all.into_iter()
        .map(|k| (distance(key, &k), k))
        .filter(|(d, _)| *d <= 2 && *d < key.len())
        .min()
        .map(|(_, k)| k)
}

/// The resolved scenario of a run folder: a launch or run keeps it in `config/scenario.toml`,
/// an experiment's run in `done.json`.
pub fn load_run_scenario(run_dir: &Path) -> Result<Scenario, Failure> {
    let cfg = run_dir.join("config").join("scenario.toml");
    let text = if cfg.exists() {
        std::fs::read_to_string(&cfg).map_err(|e| Failure::Io(format!("{}: {e}", cfg.display())))?
    } else {
        let done = run_dir.join("done.json");
        let v = crate::files::read_json(&done).ok_or_else(|| {
            Failure::Config(format!(
                "{}: not a run folder (no config/scenario.toml or done.json)",
                run_dir.display()
            ))
        })?;
        v["scenario"]
            .as_str()
            .ok_or_else(|| Failure::Config(format!("{}: no scenario", done.display())))?
            .to_string()
    };
    parse_stored(&text)
        .map_err(|e| Failure::Config(format!("{}: {}", run_dir.display(), e.message())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_scenario_file_is_named_with_its_line_column_and_key() {
        let dir = std::env::temp_dir().join(format!("memas-sc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("bad.toml");
        let err = |text: &str| {
            std::fs::write(&f, text).unwrap();
            resolve(Some(&f), &[]).unwrap_err().to_string()
        };
        let e = err("seed = 4\n[field]\nsize = \"big\"\n");
        assert!(e.contains("bad.toml:3:8: `field.size`:"), "{e}");
        assert!(e.contains("invalid type"), "{e}");
        let e = err("[field\nsize = 3\n");
        assert!(e.contains("bad.toml:1:7:"), "{e}");
        let e = err("[navigator]\nsocial = \"nope\"\n");
        assert!(e.contains(":2:10: `navigator.social`:"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A run stored before `navigator.variation` existed ran with uniform variation: it must
    /// not be reused for today's MeMAS default, but still is for a run without MeMAS, where
    /// variation does nothing.
    #[test]
    fn a_stored_run_from_before_a_default_changed_is_not_reused_where_it_matters() {
        let strip = |sc: &Scenario| {
            let toml = sc.to_toml();
            let kept: Vec<&str> = toml
                .lines()
                .filter(|l| !l.starts_with("variation ="))
                .collect();
            assert_eq!(kept.len() + 1, toml.lines().count(), "one key removed");
            kept.join("\n")
        };
        let memas = resolve(None, &[]).unwrap();
        assert_eq!(
            memas.navigator.social,
            memas_agents::scenario::Social::Memas
        );
        assert!(same_scenario(&memas.to_toml(), &memas));
        assert!(!same_scenario(&strip(&memas), &memas));
        // what `memas render` and `memas replay` re-simulate an old run folder with
        assert_eq!(
            parse_stored(&strip(&memas)).unwrap().navigator.variation,
            memas_agents::scenario::Variation::Uniform
        );
        let uniform = resolve(None, &["navigator.variation=uniform".into()]).unwrap();
        assert!(same_scenario(&strip(&memas), &uniform));

        let conv = resolve(None, &["navigator.social=none".into()]).unwrap();
        assert!(same_scenario(&strip(&conv), &conv));
        let other = resolve(None, &["navigator.social=none".into(), "seed=2".into()]).unwrap();
        assert!(!same_scenario(&strip(&conv), &other));
    }

    /// The same for `navigator.prediction.score` (was `cell`): it counts only where a
    /// navigator predicts.
    #[test]
    fn more_models_than_a_report_can_list_are_refused_naming_the_key() {
        let many = vec!["\"H2\""; memas_bus::admit::MAX_MODELS].join(",");
        let on = "navigator.prediction.enabled=true".to_string();
        let e = resolve(
            None,
            &[
                on.clone(),
                format!("navigator.prediction.models=[[{many}]]"),
            ],
        )
        .unwrap_err();
        let e = format!("{e:?}");
        assert!(
            e.contains("navigator.prediction.models") && e.contains("at most"),
            "{e}"
        );
        let fewer = vec!["\"H2\""; memas_bus::admit::MAX_MODELS - 1].join(",");
        let ok = resolve(
            None,
            &[on, format!("navigator.prediction.models=[[{fewer}]]")],
        );
        assert!(ok.is_ok(), "{ok:?}");
    }

    #[test]
    fn a_stored_run_from_before_the_score_default_changed_is_not_reused_where_it_predicts() {
        let strip = |sc: &Scenario| {
            let toml = sc.to_toml();
            assert!(toml.contains("\nscore = \"survival\""));
            toml.replace("\nscore = \"survival\"", "")
        };
        let on = "navigator.prediction.enabled=true".to_string();
        let predicting = resolve(
            None,
            &[on.clone(), r#"navigator.prediction.models=[["L1"]]"#.into()],
        )
        .unwrap();
        assert!(same_scenario(&predicting.to_toml(), &predicting));
        assert!(!same_scenario(&strip(&predicting), &predicting));
        let cell = resolve(
            None,
            &[
                on.clone(),
                r#"navigator.prediction.models=[["L1"]]"#.into(),
                "navigator.prediction.score=cell".into(),
            ],
        )
        .unwrap();
        assert!(same_scenario(&strip(&predicting), &cell));
        let blind = resolve(None, &[]).unwrap();
        assert!(same_scenario(&strip(&blind), &blind));
        // without prediction the whole section is inert (the predator sets' runs)
        let off = resolve(None, &[r#"navigator.prediction.models=[["L1"]]"#.into()]).unwrap();
        assert!(same_scenario(&blind.to_toml(), &off));
        assert!(!same_scenario(&blind.to_toml(), &predicting));
    }

    /// The same for the candidates' readout (was `q`) and how they model the predators (was
    /// `pooled`): they count only where a navigator holds a candidate trained on D.
    #[test]
    fn a_stored_run_from_before_the_candidates_changed_is_not_reused_where_they_predict() {
        let strip = |sc: &Scenario| {
            let toml = sc.to_toml();
            assert!(
                toml.contains("\nreadout = \"aram\"") && toml.contains("\nopponents = \"apart\"")
            );
            toml.replace("\nreadout = \"aram\"", "")
                .replace("\nopponents = \"apart\"", "")
        };
        let on = "navigator.prediction.enabled=true".to_string();
        let h2 = resolve(
            None,
            &[on.clone(), r#"navigator.prediction.models=[["H2"]]"#.into()],
        )
        .unwrap();
        assert!(same_scenario(&h2.to_toml(), &h2));
        assert!(!same_scenario(&strip(&h2), &h2));
        let spec_reading = resolve(
            None,
            &[
                on.clone(),
                r#"navigator.prediction.models=[["H2"]]"#.into(),
                "navigator.prediction.readout=q".into(),
                "navigator.prediction.opponents=pooled".into(),
            ],
        )
        .unwrap();
        assert!(same_scenario(&strip(&h2), &spec_reading));
        // Fig. 5's actual model and runs without prediction are untouched by the change
        for set in [
            vec![
                on.clone(),
                r#"navigator.prediction.models=[["actual"]]"#.into(),
            ],
            vec!["seed=1".into()],
        ] {
            let sc = resolve(None, &set).unwrap();
            assert!(same_scenario(&strip(&sc), &sc), "{set:?}");
        }
    }

    #[test]
    fn a_set_value_the_schema_refuses_names_its_key() {
        for (set, key) in [
            ("navigator.social=foo", "`navigator.social`"),
            ("field.size=x", "`field.size`"),
            ("on_agent_crash=rstart", "`on_agent_crash`"),
        ] {
            let e = resolve(None, &["navigators=4".to_string(), set.to_string()])
                .err()
                .unwrap()
                .to_string();
            assert!(e.starts_with(&format!("--set {set}: {key}: ")), "{e}");
        }
        assert!(resolve(None, &["on_agent_crash=restart".to_string()]).is_ok());
    }

    #[test]
    fn external_commands_split_like_a_shell_and_bad_ones_name_the_key() {
        let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let sc = resolve(
            None,
            &set(&[r#"external.navigators=["", "python3 'my agent.py' --fast"]"#]),
        )
        .expect("resolves");
        let c = sc.external.commands(sc.navigators, sc.predators);
        assert_eq!(c.len(), 6);
        assert_eq!(c[0], None, "an empty entry keeps ours");
        assert_eq!(
            c[1].as_deref(),
            Some(&["python3".to_string(), "my agent.py".into(), "--fast".into()][..])
        );
        assert!(sc.snapshot_in_obs, "an external agent is sent the field");
        // the resolved file keeps the commands; a scenario without any has no [external]
        assert!(sc.to_toml().contains("[external]"));
        assert!(!resolve(None, &[]).unwrap().to_toml().contains("external"));
        let err = |o: &str| resolve(None, &set(&[o])).unwrap_err().to_string();
        assert!(err(r#"external.predators=["a", "b", "c", "d"]"#)
            .starts_with("external.predators: 4 commands for 3 slots"),);
        assert!(err(r#"external.navigators=["python3 'x"]"#)
            .starts_with("external.navigators[0]: \"python3 'x\" does not split"));
        assert!(err("external.navigatrs=[]").contains("unknown key `external.navigatrs`"));
        assert!(
            err("feild.size=9").ends_with("unknown key `feild.size`; did you mean `field.size`?"),
            "{}",
            err("feild.size=9")
        );
        assert!(!err("zzzzzz=1").contains("did you mean"));
    }

    #[test]
    fn the_default_scenario_parses_and_overrides_apply() {
        let s = resolve(None, &[]).unwrap();
        assert_eq!((s.navigators, s.predators, s.field.size), (3, 3, 12));
        let s = resolve(
            None,
            &[
                "navigators=5".into(),
                "field.size=20".into(),
                "navigator.social=none".into(),
            ],
        )
        .unwrap();
        assert_eq!((s.navigators, s.field.size), (5, 20));
        assert_eq!(s.world().navigators, 5);
        assert_eq!(s.agents_view().field.size, 20);
    }

    #[test]
    fn predator_files_a_scenario_needs_are_named() {
        let e = |set: &[&str]| {
            let sc = resolve(None, &set.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap();
            check_files(&sc).unwrap_err().to_string()
        };
        assert!(e(&["predator.policy=learn"]).starts_with("predator.checkpoints"));
        assert!(e(&["predator.policy=frozen"]).starts_with("predator.checkpoints"));
        assert!(e(&["predator.record=x"]).starts_with("predator.record"));
        let m = e(&[
            "navigator.prediction.enabled=true",
            "navigator.prediction.models=[[\"M1\"]]",
        ]);
        assert!(m.starts_with("navigator.prediction.data"), "{m}");
        let m = e(&[
            "predator.policy=frozen",
            "predator.checkpoints=/nonexistent/memas",
        ]);
        assert!(m.contains("/nonexistent/memas/predator-0.ckpt"), "{m}");
        // the default scenario needs no file
        check_files(&resolve(None, &[]).unwrap()).unwrap();
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = resolve(None, &["field.sise=3".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("field.sise"), "{e}");
        let dir = std::env::temp_dir().join(format!("memas-sc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.toml");
        std::fs::write(&p, "missions = 3\n[field]\nmiens = 4\n").unwrap();
        let e = resolve(Some(&p), &[]).unwrap_err().to_string();
        assert!(e.contains("miens"), "{e}");
        let e = resolve(None, &["navigators=500".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("navigators"), "{e}");
    }

    /// Waits and cadences never change a result, so a finished run is reused under others;
    /// the step times are part of what a run reports, so a run without them is not.
    #[test]
    fn a_stored_run_is_reused_under_other_waits_but_not_without_its_step_times() {
        let stored = resolve(None, &[]).unwrap().to_toml();
        for set in [
            "runtime.deadline_s=30.0",
            "runtime.startup_s=5.0",
            "runtime.checkpoint_every=0",
            "runtime.status_ms=20",
        ] {
            assert!(
                same_scenario(&stored, &resolve(None, &[set.into()]).unwrap()),
                "{set}"
            );
        }
        let timed = resolve(None, &["runtime.measure_steps=true".into()]).unwrap();
        assert!(!same_scenario(&stored, &timed));
    }

    #[test]
    fn runtime_values_out_of_range_are_named() {
        for (set, key) in [
            ("runtime.status_ms=0", "runtime.status_ms"),
            ("runtime.status_ms=100000", "runtime.status_ms"),
            ("runtime.deadline_s=-1.0", "runtime.deadline_s"),
        ] {
            let e = resolve(None, &[set.to_string()]).unwrap_err().to_string();
            assert!(e.starts_with(key), "{set}: {e}");
        }
        let sc = resolve(None, &["runtime.status_ms=20".to_string()]).unwrap();
        assert_eq!(
            sc.agents_view().runtime.loop_timing().status_every,
            std::time::Duration::from_millis(20)
        );
    }
}
