//! Reading a reproduction folder for the claims: each quantity per seed (`blocks.csv`, and
//! Table 3's figures from `summary.json`), with what identifies the runs behind it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::How;
use crate::experiments::evidence::{Cost, Evidence, Figure};
use crate::experiments::verdicts::Estimate;

/// What a quantity reads.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Read {
    /// Success at the last block (`None`), at the block ending at K, or over all blocks.
    Success(Option<usize>),
    Mean,
    /// Table 3's per-navigator figure (`mt`, `pn`, `pt`), one navigator's or their mean.
    Cost(Cost, Option<usize>),
}

#[derive(Debug, Clone, PartialEq)]
pub(super) struct Quantity {
    pub(super) experiment: String,
    pub(super) method: String,
    pub(super) read: Read,
}

impl Quantity {
    pub(super) fn parse(q: &str) -> Result<Quantity, String> {
        let bad = || format!("`{q}` is not EXPERIMENT/METHOD[@mean|@K|.mt|.pn|.pt[k]]");
        let (experiment, rest) = q.split_once('/').ok_or_else(bad)?;
        let (method, read) = if let Some((m, at)) = rest.split_once('@') {
            let read = match at {
                "mean" => Read::Mean,
                k => Read::Success(Some(k.parse().map_err(|_| bad())?)),
            };
            (m, read)
        } else if let Some((m, field)) = rest.split_once('.') {
            let (name, k) = match field.split_once('[') {
                Some((n, k)) => (
                    n,
                    Some(
                        k.strip_suffix(']')
                            .and_then(|k| k.parse().ok())
                            .ok_or_else(bad)?,
                    ),
                ),
                None => (field, None),
            };
            let cost = Cost::parse(name).ok_or_else(bad)?;
            (m, Read::Cost(cost, k))
        } else {
            (rest, Read::Success(None))
        };
        if experiment.is_empty() || method.is_empty() {
            return Err(bad());
        }
        Ok(Quantity {
            experiment: experiment.into(),
            method: method.into(),
            read,
        })
    }
}

/// Our value of a quantity: one per seed, or one number (a summary of an older build, which
/// kept Table 3's means only).
#[derive(Debug, Clone)]
pub(super) enum Ours {
    Seeds(BTreeMap<u64, f64>),
    Scalar(f64),
}

/// A quantity read, with what identifies the evidence behind it: the digests of the runs it
/// reads (and which of their navigators, and what of them), so that two quantities that read
/// the same runs the same way are known to be one result.
#[derive(Debug, Clone)]
pub(super) struct Evidenced {
    pub(super) ours: Ours,
    pub(super) evidence: String,
}

/// An experiment's success rates: per (method, seed) each block's (end, success %).
pub(super) type Curves = BTreeMap<(String, u64), Vec<(usize, f64)>>;

/// The results of a reproduction folder, read on demand: per experiment its `blocks.csv`
/// (success per seed and block) and `summary.json`.
pub struct Results {
    out: PathBuf,
    blocks: BTreeMap<String, Option<Curves>>,
    summaries: BTreeMap<String, Option<Value>>,
}

impl Results {
    pub fn new(out: &Path) -> Results {
        Results {
            out: out.to_path_buf(),
            blocks: BTreeMap::new(),
            summaries: BTreeMap::new(),
        }
    }

    fn summary(&mut self, exp: &str) -> Option<&Value> {
        let path = self.out.join(exp).join("summary.json");
        self.summaries
            .entry(exp.to_string())
            .or_insert_with(|| crate::files::read_json(&path))
            .as_ref()
    }

    fn blocks(&mut self, exp: &str) -> Option<&Curves> {
        let path = self.out.join(exp).join("blocks.csv");
        self.blocks
            .entry(exp.to_string())
            .or_insert_with(|| {
                let text = std::fs::read_to_string(path).ok()?;
                let mut m = Curves::new();
                for line in text.lines().skip(1) {
                    let f: Vec<&str> = line.split(',').collect();
                    let (Some(name), Some(seed), Some(end), Some(success)) =
                        (f.first(), f.get(1), f.get(2), f.get(3))
                    else {
                        continue;
                    };
                    let (Ok(seed), Ok(end), Ok(success)) =
                        (seed.parse(), end.parse(), success.parse())
                    else {
                        continue;
                    };
                    m.entry((name.to_string(), seed))
                        .or_default()
                        .push((end, success));
                }
                Some(m)
            })
            .as_ref()
    }

    /// What identifies the runs a quantity reads: their digests by seed (the classic task
    /// keeps them under `learners`), which navigators, and the read; a method without digests
    /// (a combination of others) is its own.
    fn evidence(&mut self, q: &Quantity) -> String {
        let read = format!("{:?}", q.read);
        let own = format!("{}/{}|{read}", q.experiment, q.method);
        // a digest covers the runs' outcomes, not their timings: a cost is its own
        if matches!(q.read, Read::Cost(..)) {
            return own;
        }
        let Some(ev) = self.evidence_of(&q.experiment, &q.method) else {
            return own;
        };
        if ev.digests.is_empty() {
            return own;
        }
        format!("{:?}|{:?}|{read}", ev.digests, ev.navigators)
    }

    /// The evidence of `method` in experiment `exp`'s summary (the classic task keeps its
    /// methods under `learners`).
    fn evidence_of(&mut self, exp: &str, method: &str) -> Option<Evidence> {
        let s = self.summary(exp)?;
        let m = if s["methods"].is_object() {
            &s["methods"][method]
        } else {
            &s["learners"][method]
        };
        Some(Evidence::of(m))
    }

    pub(super) fn read(&mut self, q: &Quantity) -> Result<Evidenced, String> {
        let evidence = self.evidence(q);
        let ours = self.ours(q)?;
        Ok(Evidenced { ours, evidence })
    }

    fn ours(&mut self, q: &Quantity) -> Result<Ours, String> {
        if let Read::Cost(cost, k) = q.read {
            let (exp, method) = (&q.experiment, &q.method);
            let ev = self
                .evidence_of(exp, method)
                .ok_or_else(|| format!("{exp} has no summary.json"))?;
            // a navigator without a figure (null) is not skipped: `.pt[2]` is navigator 2's
            let pick = |navs: &[Figure]| -> Option<f64> {
                match k {
                    Some(k) => navs.get(k).copied().flatten(),
                    None => {
                        let v: Option<Vec<f64>> = navs.iter().copied().collect();
                        v.filter(|v| !v.is_empty())
                            .map(|v| v.iter().sum::<f64>() / v.len() as f64)
                    }
                }
            };
            let no_nav = || format!("{exp}/{method}: no navigator {}", k.unwrap_or(0));
            // per seed, each navigator's figure (this build's summaries)
            if let Some(by_seed) = ev
                .prediction_by_seed
                .as_ref()
                .filter(|_| !ev.seeds.is_empty())
            {
                let mut out = BTreeMap::new();
                for (seed, navs) in ev.seeds.iter().zip(cost.of(by_seed)) {
                    out.insert(*seed, pick(navs).ok_or_else(no_nav)?);
                }
                return Ok(Ours::Seeds(out));
            }
            let navs = ev
                .prediction_per_navigator
                .as_ref()
                .map(|p| cost.of(p))
                .ok_or_else(|| format!("{exp}/{method} has no {}", cost.field()))?;
            return pick(navs).map(Ours::Scalar).ok_or_else(no_nav);
        }
        let exp = q.experiment.clone();
        let b = self
            .blocks(&exp)
            .ok_or_else(|| format!("{exp} was not run (no {exp}/blocks.csv)"))?;
        let mut seeds = BTreeMap::new();
        for ((m, seed), blocks) in b.range((q.method.clone(), 0)..=(q.method.clone(), u64::MAX)) {
            debug_assert_eq!(m, &q.method);
            let v = match q.read {
                Read::Success(None) => blocks.last().map(|b| b.1),
                Read::Success(Some(k)) => blocks.iter().find(|b| b.0 == k).map(|b| b.1),
                Read::Mean => {
                    Some(blocks.iter().map(|b| b.1).sum::<f64>() / blocks.len().max(1) as f64)
                }
                Read::Cost(..) => unreachable!("read above"),
            };
            if let Some(v) = v {
                seeds.insert(*seed, v);
            }
        }
        if seeds.is_empty() {
            return Err(match (b.keys().any(|(m, _)| *m == q.method), &q.read) {
                (true, Read::Success(Some(k))) => {
                    format!("{exp}/{}: no block ends at mission {k}", q.method)
                }
                _ => format!("{exp} has no results for `{}`", q.method),
            });
        }
        Ok(Ours::Seeds(seeds))
    }
}

pub(super) fn values(x: &BTreeMap<u64, f64>) -> Vec<f64> {
    x.values().copied().collect()
}

/// a − b: paired over seeds within one experiment (on the same seeds), else Welch's.
pub(super) fn difference(qa: &Quantity, a: &Ours, qb: &Quantity, b: &Ours) -> (Estimate, How) {
    match (a, b) {
        (Ours::Seeds(x), Ours::Seeds(y))
            if qa.experiment == qb.experiment && x.keys().eq(y.keys()) =>
        {
            let d: Vec<f64> = x.iter().map(|(s, v)| v - y[s]).collect();
            (Estimate::one(&d), How::Paired)
        }
        (Ours::Seeds(x), Ours::Seeds(y)) => (Estimate::welch(&values(x), &values(y)), How::Welch),
        _ => (scalar(value_of(a) - value_of(b)), How::Scalar),
    }
}

/// A single number as an estimate with no interval.
pub(super) fn scalar(v: f64) -> Estimate {
    Estimate {
        mean: v,
        se: f64::NAN,
        df: 0.0,
        n: usize::MAX,
    }
}

pub(super) fn value_of(o: &Ours) -> f64 {
    match o {
        Ours::Seeds(x) => Estimate::one(&values(x)).mean,
        Ours::Scalar(v) => *v,
    }
}

/// A quantity as the report names it (`fig4/memas` → `memas`, with what it reads).
pub(super) fn name(q: &Quantity) -> String {
    let m = &q.method;
    match &q.read {
        Read::Success(None) => format!("{}/{m}", q.experiment),
        Read::Success(Some(k)) => format!("{}/{m} at {k}", q.experiment),
        Read::Mean => format!("{}/{m} (mean over missions)", q.experiment),
        Read::Cost(f, None) => format!("{}/{m} {}", q.experiment, f.field()),
        Read::Cost(f, Some(k)) => format!("{}/{m} {}[{k}]", q.experiment, f.field()),
    }
}
