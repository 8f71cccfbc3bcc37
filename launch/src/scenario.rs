//! Scenario files (`launch/scenarios/*.toml`): strict parsing (an unknown key is an error
//! naming it), `--set KEY=VALUE` overrides, and the resolved file every process reads.

use std::collections::BTreeMap;
use std::path::Path;

use memas_agents::scenario::{EvaluateSpec, NavigatorSpec, PredatorSpec};
use memas_world::scenario::{ChangedDefault, FieldSpec, RuntimeSpec, WorldScenario};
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
    /// Missions per block of the reports (the world's `block`).
    pub block: u64,
    pub field: FieldSpec,
    pub runtime: RuntimeSpec,
    pub navigator: NavigatorSpec,
    pub predator: PredatorSpec,
    /// Commands outside MeMAS-P that take agents' places (docs/python.md).
    #[serde(skip_serializing_if = "ExternalSpec::is_empty")]
    pub external: ExternalSpec,
    /// The navigators of a run, frozen at one of its checkpoints (`memas evaluate`).
    #[serde(skip_serializing_if = "EvaluateSpec::is_empty")]
    pub evaluate: EvaluateSpec,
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
            block: w.block,
            field: w.field,
            runtime: w.runtime,
            navigator: NavigatorSpec::default(),
            predator: PredatorSpec::default(),
            external: ExternalSpec::default(),
            evaluate: EvaluateSpec::default(),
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
            // (as `--resume` judges it: a summary that does not say it stopped is finished)
            let finished = crate::files::read_json(&p.join("summary.json"))
                .is_some_and(|s| s["complete"] != false);
            let hint = match (p.join("config").join("scenario.toml").is_file(), finished) {
                (true, true) => format!(
                    "; it holds a finished run: `memas launch --resume {0} --missions M` extends \
                     it to M missions, `memas evaluate {0}` evaluates its navigators",
                    p.display()
                ),
                (true, false) => {
                    format!("; it holds a run: `--resume {}` continues it", p.display())
                }
                (false, _) => String::new(),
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
    // the tables the resolved file leaves out while they are empty
    known.insert(
        "external".into(),
        toml::Value::try_from(ExternalSpec::default()).expect("defaults serialise"),
    );
    known.insert(
        "evaluate".into(),
        toml::Value::try_from(EvaluateSpec::default()).expect("defaults serialise"),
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
    // each section checks its own keys, in the crate that reads them
    let named =
        |e: memas_world::mission::ConfigError| Failure::Config(format!("{}: {}", e.key, e.message));
    sc.world().validate().map_err(named)?;
    sc.agents_view().validate().map_err(named)?;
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
    Ok(sc)
}

/// Check the files a scenario reads (predator checkpoints, opponent data) before anything is
/// written: a missing, truncated, corrupt or foreign file is a config error naming the key and
/// the file. (The keys themselves were checked by [`resolve`].)
pub fn check_files(sc: &Scenario) -> Result<(), Failure> {
    use memas_agents::scenario::PredatorPolicy;
    use memas_agents::store;
    let p = &sc.navigator.prediction;
    let need = p.needs(0..sc.navigators);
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
        store::load_predators(Path::new(&sc.predator.switch_to), sc.predators)
            .map_err(|e| Failure::Config(format!("predator.switch_to: {e}")))?;
    }
    if !p.queries.is_empty() {
        check_queries(sc)?;
    }
    if !sc.evaluate.is_empty() {
        check_evaluate(sc)?;
    }
    if need.data {
        let d = store::load_opponent_data(p.data_path().map_err(Failure::Config)?)
            .map_err(|e| Failure::Config(format!("navigator.prediction.data: {e}")))?;
        d.segments(p.opponents, sc.predators, &p.data)
            .map_err(Failure::Config)?;
    }
    Ok(())
}

/// `[evaluate]`: every navigator's checkpoint there, and no navigator of the user's (an
/// external policy keeps its own state).
fn check_evaluate(sc: &Scenario) -> Result<(), Failure> {
    let e = &sc.evaluate;
    let external = sc.external.commands(sc.navigators, sc.predators);
    if external[..sc.navigators].iter().any(Option::is_some) {
        return Err(Failure::Config(
            "evaluate: an external navigator (external.navigators) keeps its own state; only \
             ours are frozen from a checkpoint"
                .into(),
        ));
    }
    for i in 0..sc.navigators {
        let f = memas_agents::process::learnt_path(e, i);
        if !f.is_file() {
            return Err(Failure::Config(format!(
                "evaluate.from: no checkpoint of navigator-{i} at mission {} ({})",
                e.mission,
                f.display()
            )));
        }
    }
    Ok(())
}

/// `sc` as run in the folder `dir`: a relative `navigator.prediction.queries` is a folder of
/// the run's (each run of an experiment writes its own logs).
pub fn in_run_folder(sc: &Scenario, dir: &Path) -> Scenario {
    let mut sc = sc.clone();
    let q = &mut sc.navigator.prediction.queries;
    if !q.is_empty() && Path::new(q.as_str()).is_relative() {
        *q = dir.join(q.as_str()).display().to_string();
    }
    sc
}

/// `navigator.prediction.queries`: a folder (or none yet) that the logs can go into when the
/// run ends, and a run that is not restarted from a checkpoint (its logs would start there).
fn check_queries(sc: &Scenario) -> Result<(), Failure> {
    let dir = Path::new(&sc.navigator.prediction.queries);
    let key = "navigator.prediction.queries";
    if sc.on_agent_crash == crate::scenario::CrashPolicy::Restart {
        return Err(Failure::Config(format!(
            "{key} with on_agent_crash = \"restart\": not supported (a restarted navigator's \
             query log would start at its checkpoint)"
        )));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Failure::Config(format!(
            "{key}: {} is not a folder",
            dir.display()
        )));
    }
    Ok(())
}

/// Keys whose *default* changed after runs were stored, each declared beside its default in
/// its section: a stored scenario without the key ran with the value it had then.
fn changed_defaults() -> impl Iterator<Item = &'static ChangedDefault> {
    memas_agents::scenario::AgentScenario::changed_defaults()
}

/// Parse a resolved scenario file written by this or an earlier build: keys added since take
/// their defaults, but a key whose default changed since ([`ChangedDefault`]) that the file
/// lacks takes the value the stored run had.
pub fn parse_stored(stored: &str) -> Result<Scenario, toml::de::Error> {
    let mut table = stored.parse::<toml::Table>()?;
    for changed in changed_defaults() {
        let (path, key) = changed.key.rsplit_once('.').unwrap_or(("", changed.key));
        let mut t = Some(&mut table);
        for section in path.split('.').filter(|s| !s.is_empty()) {
            t = match t.and_then(|t| t.get_mut(section)) {
                Some(toml::Value::Table(inner)) => Some(inner),
                _ => None,
            };
        }
        if let Some(t) = t {
            t.entry(key)
                .or_insert_with(|| toml::Value::String(changed.was.into()));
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
    /// waits, cadences and checkpoints, and the reports' `block` — but not `runtime.measure_steps`, which adds the step
    /// times to what the run reports.
    fn without_inert_settings(mut self) -> Scenario {
        self.navigator = self.navigator.without_inert_settings();
        // what a run reports, not what it does
        self.block = Scenario::default().block;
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
mod tests;
