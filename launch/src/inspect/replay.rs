//! `memas replay RUN_DIR`: re-run a recorded run in one process from its scenario and seed
//! and check, service by service, that every message equals the run's message log; then
//! recompute the run's metrics from the log and compare them with its `summary.json`.
//!
//! What is compared: each process's published frames, grouped per service (the order across
//! services depends on timing, the order within one service of one publisher does not).
//! Frames of [`TIMING_KINDS`] (barrier hellos, repeated shutdowns, status) are skipped, and
//! [`VOLATILE_FIELDS`] (pids, wall-clock seconds) are not compared.

use std::collections::BTreeMap;
use std::path::Path;

use memas_bus::messages::{decode_any, Kind, TIMING_KINDS, VOLATILE_FIELDS};
use memas_bus::record::{read_log, Log};
use memas_bus::{decode_header, Topic};
use memas_world::{NavigatorResult, Outcome};
use serde_json::Value;

use crate::report::blocks::blocks;
use crate::run::in_process::run_in_process_recorded;
use crate::run::procs::log_path;
use crate::run::spawn::process_labels;
use crate::scenario::{check_files, load_run_scenario};
use crate::Failure;

/// Where a replayed message first differs from the log.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    pub mission: u64,
    pub step: u32,
    pub service: String,
    /// The publishing process.
    pub node: String,
    /// Dotted path of the first differing field (`body.state[3]`), or what is wrong.
    pub field: String,
    pub log: String,
    pub replay: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mission {}, step {}, service {} (published by {}), field {}: log {}, replay {}",
            self.mission, self.step, self.service, self.node, self.field, self.log, self.replay
        )
    }
}

/// A log whose tail was cut or damaged.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncated {
    pub node: String,
    pub dropped_bytes: usize,
    pub frames_kept: usize,
    pub why: String,
}

/// One metric recomputed from the log, beside the run's summary.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricCheck {
    pub name: &'static str,
    pub from_log: Value,
    pub summary: Value,
    pub equal: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    pub logs: usize,
    pub missions: u64,
    /// The run wrote its summary (it was not stopped early).
    pub finished: bool,
    /// Frames compared (both sides present), and the services they were on.
    pub frames: u64,
    pub streams: usize,
    pub truncated: Vec<Truncated>,
    pub mismatch: Option<Mismatch>,
    /// Empty when a log was truncated or the run left no summary.
    pub metrics: Vec<MetricCheck>,
    /// The replay's digest beside the summary's (when there is a summary).
    pub digest: (String, Option<String>),
}

impl ReplayReport {
    pub fn identical(&self) -> bool {
        self.mismatch.is_none() && self.metrics.iter().all(|m| m.equal) && self.digest_equal()
    }

    fn digest_equal(&self) -> bool {
        // a truncated run never finished: its summary (if any) is not this replay's
        self.digest.1.as_ref().is_none_or(|d| *d == self.digest.0) || !self.truncated.is_empty()
    }
}

/// Replay the run in `run_dir` against its logs.
pub fn replay(run_dir: &Path) -> Result<ReplayReport, Failure> {
    let sc = load_run_scenario(run_dir)?;
    check_files(&sc)?;
    let labels = process_labels(&sc);
    let logs = read_logs(run_dir, &labels)?;
    let run_id = &logs[0].header.run_id;
    let id =
        memas_bus::process::parse_run_id(run_id).map_err(|e| Failure::Config(e.to_string()))?;
    let truncated: Vec<Truncated> = logs
        .iter()
        .filter_map(|l| {
            l.tail.as_ref().map(|why| Truncated {
                node: l.header.node.clone(),
                dropped_bytes: l.dropped_bytes,
                frames_kept: l.frames.len(),
                why: why.clone(),
            })
        })
        .collect();
    // a run that was killed is replayed as far as its world got
    let last_mission = logs[0]
        .frames
        .iter()
        .filter_map(|(_, f)| decode_header(f).ok())
        .map(|h| h.mission)
        .max()
        .unwrap_or(0);
    let mut short = sc.clone();
    short.missions = sc.missions.min(last_mission + 1).max(1);
    let mut sinks: Vec<Vec<(Topic, Vec<u8>)>> = vec![Vec::new(); labels.len()];
    let result = run_in_process_recorded(&short, id, None, &mut sinks)?;

    // a run that stopped early (a killed process, Ctrl-C) wrote a summary of what it did,
    // marked incomplete, or none; its logs end where each process stopped, which is no
    // mismatch, and its metrics are not a whole run's
    let summary =
        crate::files::read_json(&run_dir.join("summary.json")).filter(|s| s["complete"] != false);
    let finished = summary.is_some();
    // the replay ends where the world's log does; what the other logs hold after that (a
    // cut world.log, a world killed first) was not replayed, which is no mismatch
    let (frames, streams, first) = compare_logs(&labels, &logs, &sinks, short.missions, finished);

    let metrics = match (&summary, truncated.is_empty()) {
        (Some(s), true) => metrics_from_logs(&sc, &logs, s),
        _ => Vec::new(),
    };
    Ok(ReplayReport {
        logs: logs.len(),
        missions: short.missions,
        finished,
        frames,
        streams,
        truncated,
        mismatch: first,
        metrics,
        digest: (
            result.digest,
            summary.and_then(|s| s["digest"].as_str().map(str::to_string)),
        ),
    })
}

/// Every process's message log of the run in `run_dir` (`labels`, in node order), each
/// checked to be of this protocol, of its process and of one run.
fn read_logs(run_dir: &Path, labels: &[String]) -> Result<Vec<Log>, Failure> {
    let mut logs: Vec<Log> = Vec::new();
    for l in labels {
        let p = log_path(run_dir, l);
        let bytes = std::fs::read(&p).map_err(|e| {
            Failure::Config(format!(
                "{}: {e} (was the run started with --record?)",
                p.display()
            ))
        })?;
        let log = read_log(&bytes).map_err(|e| Failure::Config(format!("{}: {e}", p.display())))?;
        if log.header.protocol != memas_bus::codec::PROTOCOL_VERSION {
            return Err(Failure::Config(format!(
                "{}: recorded with protocol version {}, this build speaks version {}: replay it with the build that recorded it",
                p.display(),
                log.header.protocol,
                memas_bus::codec::PROTOCOL_VERSION
            )));
        }
        if log.header.node != *l {
            return Err(Failure::Config(format!(
                "{}: the log of {}, not of {l}",
                p.display(),
                log.header.node
            )));
        }
        logs.push(log);
    }
    let run_id = &logs[0].header.run_id;
    if let Some(l) = logs.iter().find(|l| l.header.run_id != *run_id) {
        return Err(Failure::Config(format!(
            "{}: run {}, but world.log is of run {run_id}",
            log_path(run_dir, &l.header.node).display(),
            l.header.run_id
        )));
    }
    Ok(logs)
}

/// Each process's log against the frames its replay published, service by service, up to
/// mission `replayed_to`: the frames compared, the streams, and the earliest mismatch. A log
/// cut short (or of a run that did not finish) may end early without a mismatch.
fn compare_logs(
    labels: &[String],
    logs: &[Log],
    sinks: &[Vec<(Topic, Vec<u8>)>],
    replayed_to: u64,
    finished: bool,
) -> (u64, usize, Option<Mismatch>) {
    let mut frames = 0u64;
    let mut streams = 0usize;
    let mut first: Option<Mismatch> = None;
    for ((label, log), replayed) in labels.iter().zip(logs).zip(sinks) {
        let want = by_service(replayed);
        let kept: Vec<(Topic, Vec<u8>)> = log
            .frames
            .iter()
            .filter(|(_, f)| decode_header(f).map_or(true, |h| h.mission < replayed_to))
            .cloned()
            .collect();
        let got = by_service(&kept);
        let cut = log.tail.is_some() || !finished;
        for topic in want
            .keys()
            .chain(got.keys().filter(|t| !want.contains_key(t)))
        {
            streams += 1;
            let (w, g) = (
                want.get(topic).map_or(&[][..], |v| &v[..]),
                got.get(topic).map_or(&[][..], |v| &v[..]),
            );
            let (n, m) = compare_stream(label, *topic, w, g, cut);
            frames += n;
            if let Some(m) = m {
                if first
                    .as_ref()
                    .is_none_or(|f| (m.mission, m.step) < (f.mission, f.step))
                {
                    first = Some(m);
                }
            }
        }
    }
    (frames, streams, first)
}

/// The frames of one publisher per service, without the timing-dependent kinds.
fn by_service(frames: &[(Topic, Vec<u8>)]) -> BTreeMap<Topic, Vec<&[u8]>> {
    let mut m: BTreeMap<Topic, Vec<&[u8]>> = BTreeMap::new();
    for (t, f) in frames {
        let timing = decode_header(f)
            .ok()
            .and_then(|h| Kind::from_u16(h.kind))
            .is_some_and(|k| TIMING_KINDS.contains(&k));
        if !timing {
            m.entry(*t).or_default().push(f);
        }
    }
    m
}

/// Compare one service's frames: how many pairs were compared, and the first mismatch. A
/// log that was `cut` may end early without that being a mismatch.
fn compare_stream(
    node: &str,
    topic: Topic,
    want: &[&[u8]],
    got: &[&[u8]],
    cut: bool,
) -> (u64, Option<Mismatch>) {
    let at = |f: &[u8]| decode_header(f).map_or((u64::MAX, u32::MAX), |h| (h.mission, h.step));
    let mismatch = |f: &[u8], field: String, log: String, replay: String| {
        let (mission, step) = at(f);
        Mismatch {
            mission,
            step,
            service: topic.name(),
            node: node.to_string(),
            field,
            log,
            replay,
        }
    };
    for (k, (w, g)) in want.iter().zip(got).enumerate() {
        if let Some((field, log, replay)) = first_difference(g, w) {
            return (k as u64 + 1, Some(mismatch(w, field, log, replay)));
        }
    }
    let n = want.len().min(got.len()) as u64;
    if got.len() > want.len() {
        let extra = got[want.len()];
        let what = decode_header(extra)
            .ok()
            .and_then(|h| Kind::from_u16(h.kind))
            .map_or("an extra frame".to_string(), |k| {
                format!("an extra {} frame", k.name())
            });
        return (
            n,
            Some(mismatch(extra, "frame".into(), what, "nothing".into())),
        );
    }
    if want.len() > got.len() && !cut {
        let missing = want[got.len()];
        return (
            n,
            Some(mismatch(
                missing,
                "frame".into(),
                "nothing".into(),
                "a frame".into(),
            )),
        );
    }
    (n, None)
}

/// The first field where the logged frame differs from the replayed one, ignoring
/// [`VOLATILE_FIELDS`]: `(field path, log value, replay value)`.
fn first_difference(log: &[u8], replay: &[u8]) -> Option<(String, String, String)> {
    if log == replay {
        return None;
    }
    let (rh, rb) = match decode_any(replay) {
        Ok(x) => x,
        Err(e) => return Some(("frame".into(), "?".into(), format!("undecodable: {e}"))),
    };
    let (lh, lb) = match decode_any(log) {
        Ok(x) => x,
        Err(e) => {
            return Some((
                "frame".into(),
                format!("undecodable ({e})"),
                format!("a {} frame", kind_name(rh.kind)),
            ))
        }
    };
    let value = |v: Result<Value, serde_json::Error>| v.unwrap_or(Value::Null);
    let header = diff(
        &value(serde_json::to_value(lh)),
        &value(serde_json::to_value(rh)),
        "header".into(),
        &[],
    );
    let volatile: Vec<&str> = Kind::from_u16(rh.kind)
        .map(|k| {
            VOLATILE_FIELDS
                .iter()
                .filter(|(vk, _)| *vk == k)
                .map(|(_, f)| *f)
                .collect()
        })
        .unwrap_or_default();
    header.or_else(|| {
        diff(
            &value(serde_json::to_value(lb)),
            &value(serde_json::to_value(rb)),
            "body".into(),
            &volatile,
        )
    })
}

fn kind_name(kind: u16) -> &'static str {
    Kind::from_u16(kind).map_or("unknown", Kind::name)
}

/// First difference between two JSON values, depth first; `volatile` names fields of the
/// message body that are not compared.
fn diff(a: &Value, b: &Value, path: String, volatile: &[&str]) -> Option<(String, String, String)> {
    let here = || Some((path.clone(), short(a), short(b)));
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            // bodies are {"Kind": {fields}}: the fields sit two levels below "body"
            let body_fields = path.starts_with("body.") && !path[5..].contains('.');
            for (k, va) in x {
                if body_fields && volatile.contains(&k.as_str()) {
                    continue;
                }
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                match y.get(k) {
                    Some(vb) => {
                        if let Some(d) = diff(va, vb, p, volatile) {
                            return Some(d);
                        }
                    }
                    None => return Some((p, short(va), "absent".into())),
                }
            }
            y.keys()
                .find(|k| !x.contains_key(*k))
                .map(|k| (format!("{path}.{k}"), "absent".into(), short(&y[k])))
        }
        (Value::Array(x), Value::Array(y)) => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                if let Some(d) = diff(va, vb, format!("{path}[{i}]"), volatile) {
                    return Some(d);
                }
            }
            if x.len() != y.len() {
                return Some((
                    format!("{path}.len"),
                    x.len().to_string(),
                    y.len().to_string(),
                ));
            }
            None
        }
        _ if a == b => None,
        _ => here(),
    }
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 60 {
        format!("{}…", s.chars().take(57).collect::<String>())
    } else {
        s
    }
}

/// Success by block, steps and F2 nodes recomputed from the logs (the world's observations
/// and the navigators' last reports), each beside the summary's value.
fn metrics_from_logs(
    sc: &crate::scenario::Scenario,
    logs: &[Log],
    summary: &Value,
) -> Vec<MetricCheck> {
    let navs = sc.navigators;
    // per mission: each navigator's first outcome, and the last step observed
    let mut outcome: BTreeMap<u64, Vec<Option<Outcome>>> = BTreeMap::new();
    let mut last_step: BTreeMap<u64, u32> = BTreeMap::new();
    for (t, f) in &logs[0].frames {
        let Topic::Obs(i) = *t else { continue };
        let Ok((h, memas_bus::messages::Body::Obs(o))) = decode_any(f) else {
            continue;
        };
        let s = last_step.entry(h.mission).or_default();
        *s = (*s).max(h.step);
        let i = i as usize;
        if i < navs && o.outcome != 0 {
            let v = outcome.entry(h.mission).or_insert_with(|| vec![None; navs]);
            if v[i].is_none() {
                v[i] = Outcome::ALL.get(o.outcome as usize - 1).copied();
            }
        }
    }
    let results: Vec<Vec<NavigatorResult>> = outcome
        .values()
        .map(|v| {
            v.iter()
                .map(|o| NavigatorResult {
                    outcome: o.unwrap_or(Outcome::Timeout),
                    steps: 0,
                    start_distance: 0,
                })
                .collect()
        })
        .collect();
    let sr: Vec<f64> = blocks(&results, sc.block)
        .iter()
        .map(|(_, v)| v[0])
        .collect();
    let steps: u64 = last_step.values().map(|s| *s as u64).sum();
    let codes: Vec<f64> = logs[1..=navs]
        .iter()
        .filter_map(|l| {
            l.frames
                .iter()
                .rev()
                .find_map(|(t, f)| match (t, decode_any(f)) {
                    (Topic::Reports, Ok((_, memas_bus::messages::Body::Report(r)))) => {
                        Some(r.codes as f64)
                    }
                    _ => None,
                })
        })
        .collect();
    let f2 = codes.iter().sum::<f64>() / codes.len().max(1) as f64;
    let close = |a: &Value, b: &Value| match (a, b) {
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len()
                && x.iter().zip(y).all(|(p, q)| {
                    (p.as_f64().unwrap_or(f64::NAN) - q.as_f64().unwrap_or(f64::NAN)).abs() < 1e-9
                })
        }
        _ => (a.as_f64().unwrap_or(f64::NAN) - b.as_f64().unwrap_or(f64::NAN)).abs() < 1e-9,
    };
    [
        ("success_rate_by_block", serde_json::json!(sr)),
        ("steps", serde_json::json!(steps)),
        ("f2_nodes", serde_json::json!(f2)),
    ]
    .into_iter()
    .map(|(name, from_log)| {
        let s = summary[name].clone();
        MetricCheck {
            name,
            equal: close(&from_log, &s),
            from_log,
            summary: s,
        }
    })
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use memas_bus::codec::{encode, Header};
    use memas_bus::messages::{Act, Report};

    fn report(fitness: f64, train_s: f64) -> Vec<u8> {
        let r = Report {
            fitness,
            train_s,
            ..Default::default()
        };
        encode(&Header::new(1, 0, Kind::Report as u16, 4, 0), &r).unwrap()
    }

    #[test]
    fn wall_clock_fields_are_not_compared() {
        assert_eq!(first_difference(&report(0.5, 1.0), &report(0.5, 2.0)), None);
    }

    #[test]
    fn the_first_differing_field_is_named_with_both_values() {
        let d = first_difference(&report(0.25, 1.0), &report(0.5, 1.0)).unwrap();
        assert_eq!(
            d,
            ("body.Report.fitness".into(), "0.25".into(), "0.5".into())
        );
    }

    #[test]
    fn a_header_difference_is_found_before_the_body() {
        let a = encode(
            &Header::new(1, 0, Kind::Act as u16, 4, 7),
            &Act { action: 1 },
        )
        .unwrap();
        let b = encode(
            &Header::new(1, 0, Kind::Act as u16, 4, 8),
            &Act { action: 2 },
        )
        .unwrap();
        let d = first_difference(&a, &b).unwrap();
        assert_eq!(d.0, "header.step");
    }

    #[test]
    fn an_undecodable_logged_frame_is_a_mismatch_at_the_replayed_position() {
        let good = encode(
            &Header::new(1, 0, Kind::Act as u16, 4, 7),
            &Act { action: 1 },
        )
        .unwrap();
        let mut bad = good.clone();
        bad[0] ^= 0xff;
        let (n, m) = compare_stream("navigator-0", Topic::Act(0), &[&good], &[&bad], false);
        let m = m.unwrap();
        assert_eq!((n, m.mission, m.step, m.field.as_str()), (1, 4, 7, "frame"));
        assert!(m.log.starts_with("undecodable"), "{}", m.log);
    }

    #[test]
    fn a_cut_log_may_end_early_but_not_a_whole_one() {
        let f = encode(
            &Header::new(1, 0, Kind::Act as u16, 4, 7),
            &Act { action: 1 },
        )
        .unwrap();
        assert_eq!(
            compare_stream("w", Topic::Act(0), &[&f, &f], &[&f], true),
            (1, None)
        );
        let (_, m) = compare_stream("w", Topic::Act(0), &[&f, &f], &[&f], false);
        assert_eq!(m.unwrap().log, "nothing");
        let (_, m) = compare_stream("w", Topic::Act(0), &[&f], &[&f, &f], true);
        assert_eq!(m.unwrap().log, "an extra act frame");
    }
}
