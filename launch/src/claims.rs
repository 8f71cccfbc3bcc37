//! The paper's claims, kept as data (`launch/paper/claims.toml`), and their test against the
//! results of `memas reproduce`: each claim names quantities of our runs (`fig4/memas`,
//! `table2/s-h2@mean`, `table3/dl.pt`), and says what the paper found of them. The rules that
//! judge them are [`crate::verdicts`]'.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use crate::verdicts::{self, Estimate, Outcome, Test, ALPHA};
use crate::Failure;

/// The claims of the paper this build checks.
pub const CLAIMS: &str = include_str!("../paper/claims.toml");

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    fn list(&self) -> Vec<String> {
        match self {
            OneOrMany::One(s) => vec![s.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Greater,
    Close,
    Value,
}

/// Which `b` each `a` of a `greater` or `close` claim is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pairs {
    /// Every `a` against every `b`.
    #[default]
    All,
    /// The i-th `a` against the i-th `b`.
    Zip,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClaimDef {
    id: String,
    source: String,
    text: String,
    kind: Kind,
    a: OneOrMany,
    b: Option<OneOrMany>,
    #[serde(default)]
    pairs: Pairs,
    paper: Option<f64>,
    tol: Option<f64>,
    reading: Option<String>,
    alternative_of: Option<String>,
    why: Option<String>,
}

/// One claim of the paper.
#[derive(Debug, Clone)]
pub struct Claim {
    pub id: String,
    pub source: String,
    pub text: String,
    pub kind: Kind,
    pub a: Vec<String>,
    pub b: Vec<String>,
    pub pairs: Pairs,
    /// The paper's value (`value`) or difference (`greater`, `close`), when it gives one.
    pub paper: Option<f64>,
    pub tol: f64,
    /// A `greater` claim whose sentence states its size ("about 9.1 %"): the difference is
    /// also tested for equivalence with `paper` ± `tol`.
    pub magnitude: bool,
    /// How an ambiguous sentence is read, and the other reading.
    pub reading: Option<String>,
    /// Another reading of that claim, reported beside it and not counted.
    pub alternative_of: Option<String>,
    /// Why ours is not the paper's, when it is not: where it is measured.
    pub why: Option<String>,
}

impl Claim {
    /// The experiment the claim belongs to (its id's first word: `fig4-…`).
    pub fn experiment(&self) -> &str {
        self.id.split('-').next().unwrap_or("")
    }
}

/// Parse a claims file; a bad entry names its claim (or the line, for bad TOML).
pub fn parse(text: &str) -> Result<Vec<Claim>, Failure> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        claim: Vec<ClaimDef>,
    }
    let f: File = toml::from_str(text).map_err(|e| Failure::Config(format!("claims: {e}")))?;
    let mut out: Vec<Claim> = Vec::new();
    for d in f.claim {
        let b = d.b.as_ref().map(OneOrMany::list).unwrap_or_default();
        let a = d.a.list();
        let bad = |why: &str| Failure::Config(format!("claims: claim `{}`: {why}", d.id));
        match d.kind {
            Kind::Value if d.paper.is_none() || !b.is_empty() => {
                return Err(bad("a `value` claim needs `paper` and no `b`"))
            }
            Kind::Greater | Kind::Close if b.is_empty() => {
                return Err(bad("a `greater` or `close` claim needs `b`"))
            }
            Kind::Close if d.tol.is_none() => return Err(bad("a `close` claim needs `tol`")),
            Kind::Greater if d.tol.is_some() && d.paper.is_none() => {
                return Err(bad(
                    "a `greater` claim with `tol` states a size: it needs `paper`",
                ))
            }
            _ => {}
        }
        if d.pairs == Pairs::Zip && a.len() != b.len() {
            return Err(bad("`pairs = \"zip\"` needs as many `a` as `b`"));
        }
        if let Some(of) = &d.alternative_of {
            if !out
                .iter()
                .any(|c| &c.id == of && c.alternative_of.is_none())
            {
                return Err(bad(&format!(
                    "`alternative_of`: no claim `{of}` above this one"
                )));
            }
        }
        for q in a.iter().chain(&b) {
            Quantity::parse(q).map_err(|e| bad(&e))?;
        }
        out.push(Claim {
            magnitude: d.kind == Kind::Greater && d.tol.is_some(),
            tol: d.tol.unwrap_or(3.0),
            a,
            b,
            pairs: d.pairs,
            id: d.id,
            source: d.source,
            text: d.text,
            kind: d.kind,
            paper: d.paper,
            reading: d.reading,
            alternative_of: d.alternative_of,
            why: d.why,
        });
    }
    Ok(out)
}

/// What a quantity reads.
#[derive(Debug, Clone, PartialEq)]
enum Read {
    /// Success at the last block (`None`), at the block ending at K, or over all blocks.
    Success(Option<usize>),
    Mean,
    /// Table 3's per-navigator figure (`mt`, `pn`, `pt`), one navigator's or their mean.
    Cost(&'static str, Option<usize>),
}

#[derive(Debug, Clone, PartialEq)]
struct Quantity {
    experiment: String,
    method: String,
    read: Read,
}

impl Quantity {
    fn parse(q: &str) -> Result<Quantity, String> {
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
            let name = match name {
                "mt" => "mt_s",
                "pn" => "pn",
                "pt" => "pt_s",
                _ => return Err(bad()),
            };
            (m, Read::Cost(name, k))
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
enum Ours {
    Seeds(BTreeMap<u64, f64>),
    Scalar(f64),
}

/// A quantity read, with what identifies the evidence behind it: the digests of the runs it
/// reads (and which of their navigators, and what of them), so that two quantities that read
/// the same runs the same way are known to be one result.
#[derive(Debug, Clone)]
struct Evidenced {
    ours: Ours,
    evidence: String,
}

/// How a row's estimate was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum How {
    /// One quantity over seeds (`value`).
    Sample,
    /// A difference paired over the seeds of one experiment.
    Paired,
    /// A difference of two experiments' means, Welch's interval.
    Welch,
    /// Single numbers: no interval.
    Scalar,
}

/// A claim's comparison, one row per (a, b) pair (or per `a` of a `value` claim).
#[derive(Debug, Clone)]
pub struct Row {
    pub what: String,
    pub estimate: Estimate,
    pub how: How,
    /// The direction (`greater`) or the equivalence (`value`, `close`) test.
    pub test: Test,
    /// A `greater` claim's stated size, tested for equivalence.
    pub size: Option<Test>,
    evidence: String,
}

/// A claim's verdict: the outcome of its tests, or why it could not be tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Judged(Outcome),
    NotRun,
}

impl Verdict {
    pub const REPRODUCED: Verdict = Verdict::Judged(Outcome::Reproduced);

    pub fn text(self) -> String {
        match self {
            Verdict::Judged(o) => o.text(),
            Verdict::NotRun => "not run".into(),
        }
    }
}

/// A claim tested.
#[derive(Debug, Clone)]
pub struct Tested {
    pub claim: Claim,
    pub rows: Vec<Row>,
    pub verdict: Verdict,
    /// The claim's p-value (the largest of its tests'), when it was judged on an interval.
    pub p: Option<f64>,
    /// Its p adjusted for the family of counted claims (Holm).
    pub holm_p: Option<f64>,
    /// The most often it could pass were it false.
    pub false_pass: f64,
    /// An earlier claim of the same kind tested on the same runs read the same way: this one
    /// is not counted on its own.
    pub same_as: Option<String>,
    /// For the first claim of such a group, the others (empty when it is alone).
    pub same_runs: Vec<String>,
    /// What the headline counts for this claim and its group: the weakest verdict among
    /// them (one result must meet every figure of the paper it stands for), whatever their
    /// order in the file; its p is the group's largest.
    pub counted_verdict: Verdict,
    pub counted_p: Option<f64>,
    /// Why it could not be tested, for `NotRun`.
    pub missing: Option<String>,
}

impl Tested {
    /// Counted in the headline: not another reading, and not a later claim of a group that
    /// reads the same runs (not run claims are counted, as "not run").
    pub fn counted(&self) -> bool {
        self.claim.alternative_of.is_none() && self.same_as.is_none()
    }

    /// Counted, and still reproduced once the family is corrected (Holm at [`ALPHA`]).
    pub fn reproduced_after_holm(&self) -> bool {
        self.counted()
            && self.counted_verdict == Verdict::REPRODUCED
            && self.holm_p.is_some_and(|p| p <= ALPHA)
    }
}

/// How strong a verdict is, for the weakest of a group: reproduced, inconclusive, a
/// negative, then no judgement at all.
fn strength(v: Verdict) -> u8 {
    match v {
        Verdict::Judged(Outcome::Reproduced) => 3,
        Verdict::Judged(Outcome::Inconclusive) => 2,
        Verdict::Judged(Outcome::NotReproduced | Outcome::Differs) => 1,
        _ => 0,
    }
}

/// An experiment's success rates: per (method, seed) each block's (end, success %).
type Curves = BTreeMap<(String, u64), Vec<(usize, f64)>>;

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
            .or_insert_with(|| crate::output::read_json(&path))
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
        let Some(s) = self.summary(&q.experiment) else {
            return own;
        };
        let m = if s["methods"].is_object() {
            &s["methods"][&q.method]
        } else {
            &s["learners"][&q.method]
        };
        match m["digests"].as_array() {
            Some(d) if !d.is_empty() => {
                format!("{}|{}|{read}", Value::Array(d.clone()), m["navigators"])
            }
            _ => own,
        }
    }

    fn read(&mut self, q: &Quantity) -> Result<Evidenced, String> {
        let evidence = self.evidence(q);
        let ours = self.ours(q)?;
        Ok(Evidenced { ours, evidence })
    }

    fn ours(&mut self, q: &Quantity) -> Result<Ours, String> {
        if let Read::Cost(field, k) = &q.read {
            let (exp, method) = (&q.experiment, &q.method);
            let s = self
                .summary(exp)
                .ok_or_else(|| format!("{exp} has no summary.json"))?;
            let m = &s["methods"][method];
            // a navigator without a figure (null) is not skipped: `.pt[2]` is navigator 2's
            let pick = |navs: &[Value]| -> Option<f64> {
                match k {
                    Some(k) => navs.get(*k).and_then(Value::as_f64),
                    None => {
                        let v: Option<Vec<f64>> = navs.iter().map(Value::as_f64).collect();
                        v.filter(|v| !v.is_empty())
                            .map(|v| v.iter().sum::<f64>() / v.len() as f64)
                    }
                }
            };
            let no_nav = || format!("{exp}/{method}: no navigator {}", k.unwrap_or(0));
            // per seed, each navigator's figure (this build's summaries)
            if let (Some(by_seed), Some(seeds)) = (
                m["prediction_by_seed"][field].as_array(),
                m["seeds"].as_array(),
            ) {
                let mut out = BTreeMap::new();
                for (seed, navs) in seeds.iter().zip(by_seed) {
                    let (Some(seed), Some(navs)) = (seed.as_u64(), navs.as_array()) else {
                        continue;
                    };
                    out.insert(seed, pick(navs).ok_or_else(no_nav)?);
                }
                return Ok(Ours::Seeds(out));
            }
            let navs = m["prediction_per_navigator"][field]
                .as_array()
                .ok_or_else(|| format!("{exp}/{method} has no {field}"))?;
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

fn values(x: &BTreeMap<u64, f64>) -> Vec<f64> {
    x.values().copied().collect()
}

/// a − b: paired over seeds within one experiment (on the same seeds), else Welch's.
fn difference(qa: &Quantity, a: &Ours, qb: &Quantity, b: &Ours) -> (Estimate, How) {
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
fn scalar(v: f64) -> Estimate {
    Estimate {
        mean: v,
        se: f64::NAN,
        df: 0.0,
        n: usize::MAX,
    }
}

fn value_of(o: &Ours) -> f64 {
    match o {
        Ours::Seeds(x) => Estimate::one(&values(x)).mean,
        Ours::Scalar(v) => *v,
    }
}

/// Test every claim against the results in `r`, judging none on fewer than `min_seeds`
/// seeds: each on its own, then the same evidence found once, then the counted family
/// corrected (Holm).
pub fn test(claims: &[Claim], r: &mut Results, min_seeds: usize) -> Vec<Tested> {
    let mut tested: Vec<Tested> = claims.iter().map(|c| test_one(c, r, min_seeds)).collect();
    let mut seen: BTreeMap<(u8, Vec<String>), usize> = BTreeMap::new();
    for k in 0..tested.len() {
        let t = &tested[k];
        if t.claim.alternative_of.is_some() || t.verdict == Verdict::NotRun {
            continue;
        }
        let key = (
            t.claim.kind as u8,
            t.rows.iter().map(|r| r.evidence.clone()).collect(),
        );
        match seen.get(&key) {
            Some(&first) => {
                let (id, verdict, p) = (t.claim.id.clone(), t.verdict, t.p);
                tested[k].same_as = Some(tested[first].claim.id.clone());
                let f = &mut tested[first];
                f.same_runs.push(id);
                if strength(verdict) < strength(f.counted_verdict) {
                    f.counted_verdict = verdict;
                }
                f.counted_p = match (f.counted_p, p) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    _ => None,
                };
            }
            None => {
                seen.insert(key, k);
            }
        }
    }
    let family: Vec<Option<f64>> = tested
        .iter()
        .map(|t| t.counted_p.filter(|_| t.counted()))
        .collect();
    for (t, p) in tested.iter_mut().zip(verdicts::holm(&family)) {
        t.holm_p = p;
    }
    tested
}

fn test_one(c: &Claim, r: &mut Results, min_seeds: usize) -> Tested {
    let parse = |q: &String| Quantity::parse(q).expect("checked by parse");
    let not_run = |why: String| Tested {
        claim: c.clone(),
        rows: Vec::new(),
        verdict: Verdict::NotRun,
        p: None,
        holm_p: None,
        false_pass: 0.0,
        same_as: None,
        same_runs: Vec::new(),
        counted_verdict: Verdict::NotRun,
        counted_p: None,
        missing: Some(why),
    };
    let mut reads = BTreeMap::new();
    for q in c.a.iter().chain(&c.b) {
        match r.read(&parse(q)) {
            Ok(v) => reads.insert(q.clone(), v),
            Err(e) => return not_run(e),
        };
    }
    let pairs: Vec<(&String, Option<&String>)> = match (c.kind, c.pairs) {
        (Kind::Value, _) => c.a.iter().map(|a| (a, None)).collect(),
        (_, Pairs::Zip) => c.a.iter().zip(&c.b).map(|(a, b)| (a, Some(b))).collect(),
        (_, Pairs::All) => {
            c.a.iter()
                .flat_map(|a| c.b.iter().map(move |b| (a, Some(b))))
                .collect()
        }
    };
    let mut rows = Vec::new();
    for (a, b) in pairs {
        let (qa, ra) = (parse(a), &reads[a]);
        let (what, estimate, how, evidence) = match b {
            None => {
                let (e, how) = match &ra.ours {
                    Ours::Seeds(x) => (Estimate::one(&values(x)), How::Sample),
                    Ours::Scalar(v) => (scalar(*v), How::Scalar),
                };
                (name(&qa), e, how, ra.evidence.clone())
            }
            Some(b) => {
                let (qb, rb) = (parse(b), &reads[b]);
                let (e, how) = difference(&qa, &ra.ours, &qb, &rb.ours);
                (
                    format!("{} − {}", name(&qa), name(&qb)),
                    e,
                    how,
                    format!("{} − {}", ra.evidence, rb.evidence),
                )
            }
        };
        let test = match c.kind {
            Kind::Greater => verdicts::direction(&estimate, min_seeds),
            Kind::Close => verdicts::equivalence(&estimate, 0.0, c.tol, min_seeds),
            Kind::Value => verdicts::equivalence(
                &estimate,
                c.paper.expect("checked by parse"),
                c.tol,
                min_seeds,
            ),
        };
        let size = c.magnitude.then(|| {
            verdicts::equivalence(
                &estimate,
                c.paper.expect("checked by parse"),
                c.tol,
                min_seeds,
            )
        });
        rows.push(Row {
            what,
            estimate,
            how,
            test,
            size,
            evidence,
        });
    }
    let tests: Vec<Test> = rows
        .iter()
        .flat_map(|r| std::iter::once(r.test).chain(r.size))
        .collect();
    let (outcome, p, false_pass) = verdicts::all_of(&tests);
    Tested {
        claim: c.clone(),
        rows,
        verdict: Verdict::Judged(outcome),
        p,
        holm_p: None,
        false_pass,
        same_as: None,
        same_runs: Vec::new(),
        counted_verdict: Verdict::Judged(outcome),
        counted_p: p,
        missing: None,
    }
}

/// A quantity as the report names it (`fig4/memas` → `memas`, with what it reads).
fn name(q: &Quantity) -> String {
    let m = &q.method;
    match &q.read {
        Read::Success(None) => format!("{}/{m}", q.experiment),
        Read::Success(Some(k)) => format!("{}/{m} at {k}", q.experiment),
        Read::Mean => format!("{}/{m} (mean over missions)", q.experiment),
        Read::Cost(f, None) => format!("{}/{m} {f}", q.experiment),
        Read::Cost(f, Some(k)) => format!("{}/{m} {f}[{k}]", q.experiment),
    }
}

/// The headline's counts, over the counted claims ([`Tested::counted`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    pub counted: usize,
    pub reproduced: usize,
    pub reproduced_after_holm: usize,
    pub not_reproduced: usize,
    pub differs: usize,
    pub inconclusive: usize,
    pub too_few_seeds: usize,
    pub no_interval: usize,
    pub not_run: usize,
    /// Claims left out as the same evidence as an earlier one, and as another reading.
    pub same_evidence: usize,
    pub alternatives: usize,
    /// Counted claims judged on an interval (with a p-value).
    pub judged: usize,
}

/// Count the verdicts (each group of claims that read the same runs once, at its weakest);
/// with a bound on the expected number of passes chance alone would give were no counted
/// claim true (each claim's false-pass bound added up).
pub fn counts(tested: &[Tested]) -> (Counts, f64) {
    let mut c = Counts::default();
    let mut chance = 0.0;
    for t in tested {
        if t.claim.alternative_of.is_some() {
            c.alternatives += 1;
            continue;
        }
        if t.same_as.is_some() {
            c.same_evidence += 1;
            continue;
        }
        c.counted += 1;
        chance += t.false_pass;
        c.judged += t.counted_p.is_some() as usize;
        if t.reproduced_after_holm() {
            c.reproduced_after_holm += 1;
        }
        match t.counted_verdict {
            Verdict::NotRun => c.not_run += 1,
            Verdict::Judged(o) => match o {
                Outcome::Reproduced => c.reproduced += 1,
                Outcome::NotReproduced => c.not_reproduced += 1,
                Outcome::Differs => c.differs += 1,
                Outcome::Inconclusive => c.inconclusive += 1,
                Outcome::TooFewSeeds(_) => c.too_few_seeds += 1,
                Outcome::NoInterval => c.no_interval += 1,
            },
        }
    }
    (c, chance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_claims_parse_and_name_the_paper() {
        let c = parse(CLAIMS).unwrap();
        assert!(c.len() >= 30, "{} claims", c.len());
        for k in [
            "classic", "fig4", "fig5", "table2", "fig6", "table3", "fig7",
        ] {
            assert!(c.iter().any(|c| c.experiment() == k), "no claim of {k}");
        }
        let ids: std::collections::BTreeSet<_> = c.iter().map(|c| &c.id).collect();
        assert_eq!(ids.len(), c.len(), "claim ids are unique");
    }

    #[test]
    fn a_bad_claim_names_itself() {
        let e = parse("[[claim]]\nid = \"x-1\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\na = \"fig4/memas\"\n")
            .unwrap_err();
        assert!(
            e.to_string().contains("x-1") && e.to_string().contains("`b`"),
            "{e}"
        );
        let e = parse("[[claim]]\nid = \"x-2\"\nsource = \"s\"\ntext = \"t\"\nkind = \"value\"\na = \"fig4\"\npaper = 1.0\n")
            .unwrap_err();
        assert!(
            e.to_string().contains("x-2") && e.to_string().contains("`fig4`"),
            "{e}"
        );
        let e = parse("[[claim]]\nid = \"x\"\nsorce = \"s\"\n").unwrap_err();
        assert!(e.to_string().contains("sorce"), "{e}");
    }

    /// A reproduction folder holding only `fig4/blocks.csv` with these rows.
    fn folder(name: &str, rows: &[(&str, u64, usize, f64)]) -> Scratch {
        let d = Scratch(
            std::env::temp_dir().join(format!("memas-claims-{name}-{}", std::process::id())),
        );
        std::fs::create_dir_all(d.path().join("fig4")).unwrap();
        let mut csv = String::from("method,seed,block_end,success\n");
        for (m, s, e, v) in rows {
            csv.push_str(&format!("{m},{s},{e},{v}\n"));
        }
        std::fs::write(d.path().join("fig4").join("blocks.csv"), csv).unwrap();
        d
    }

    struct Scratch(PathBuf);

    impl Scratch {
        fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn claim(kind: &str, a: &str, b: &str, extra: &str) -> Claim {
        claim_as("fig4-t", kind, a, b, extra)
    }

    fn claim_as(id: &str, kind: &str, a: &str, b: &str, extra: &str) -> Claim {
        let list = |v: &str| {
            if v.starts_with('[') {
                v.to_string()
            } else {
                format!("\"{v}\"")
            }
        };
        let b = if b.is_empty() {
            String::new()
        } else {
            format!("b = {}\n", list(b))
        };
        parse(&format!(
            "[[claim]]\nid = \"{id}\"\nsource = \"s\"\ntext = \"t\"\nkind = \"{kind}\"\na = {}\n{b}{extra}",
            list(a)
        ))
        .unwrap()
        .remove(0)
    }

    fn one(c: Claim, r: &mut Results, min_seeds: usize) -> Tested {
        test(&[c], r, min_seeds).remove(0)
    }

    const JUDGED: fn(Outcome) -> Verdict = Verdict::Judged;

    /// `n` seeds: conv at 40 + s, memas 2 (± 0.05) above it, ae 5 above or 4 below by turns.
    fn three_methods(n: u64) -> Vec<(&'static str, u64, usize, f64)> {
        let mut rows = Vec::new();
        for s in 1..=n {
            let base = 40.0 + s as f64;
            rows.push(("conv", s, 100, base));
            rows.push(("memas", s, 100, base + 2.0 + (s % 2) as f64 * 0.1));
            rows.push(("ae", s, 100, base + if s % 2 == 0 { 5.0 } else { -4.0 }));
        }
        rows
    }

    #[test]
    fn greater_is_paired_over_seeds_and_needs_the_interval_clear_of_zero() {
        let d = folder("greater", &three_methods(10));
        let mut r = Results::new(d.path());
        let t = one(claim("greater", "fig4/memas", "fig4/conv", ""), &mut r, 10);
        assert_eq!(t.verdict, Verdict::REPRODUCED);
        assert!(t.rows[0].how == How::Paired && (t.rows[0].estimate.mean - 2.05).abs() < 1e-9);
        let t = one(claim("greater", "fig4/ae", "fig4/conv", ""), &mut r, 10);
        assert_eq!(t.verdict, JUDGED(Outcome::Inconclusive), "{:?}", t.rows);
        let t = one(claim("greater", "fig4/conv", "fig4/memas", ""), &mut r, 10);
        assert_eq!(t.verdict, JUDGED(Outcome::NotReproduced));
        let t = one(
            claim("close", "fig4/memas", "fig4/conv", "tol = 2.5\n"),
            &mut r,
            10,
        );
        assert_eq!(t.verdict, Verdict::REPRODUCED, "{:?}", t.rows);
        let t = one(
            claim("close", "fig4/memas", "fig4/conv", "tol = 1.0\n"),
            &mut r,
            10,
        );
        assert_eq!(t.verdict, JUDGED(Outcome::Differs));
    }

    #[test]
    fn one_seed_passes_nothing() {
        // the old rules read one seed's interval as 0 and passed every positive difference
        let d = folder("one-seed", &three_methods(1));
        let mut r = Results::new(d.path());
        for c in [
            claim("greater", "fig4/memas", "fig4/conv", ""),
            claim("close", "fig4/memas", "fig4/conv", "tol = 2.5\n"),
            claim("value", "fig4/conv", "", "paper = 41.0\n"),
        ] {
            let t = one(c, &mut r, 10);
            assert_eq!(
                t.verdict,
                JUDGED(Outcome::TooFewSeeds(1)),
                "{}",
                t.claim.kind as u8
            );
            assert_eq!(t.p, None);
        }
        // not even with --min-seeds 1: one seed has no interval
        let t = one(claim("greater", "fig4/memas", "fig4/conv", ""), &mut r, 1);
        assert_eq!(t.verdict, JUDGED(Outcome::TooFewSeeds(1)));
        // and nine seeds are too few for the default
        let d = folder("nine-seeds", &three_methods(9));
        let mut r = Results::new(d.path());
        let t = one(claim("greater", "fig4/memas", "fig4/conv", ""), &mut r, 10);
        assert_eq!(t.verdict, JUDGED(Outcome::TooFewSeeds(9)));
    }

    #[test]
    fn a_value_needs_its_interval_inside_the_papers_band() {
        // two seeds, 51 ± 12.7: the old rules called this a reproduction of 55, because 55
        // lay inside our wide interval
        let d = folder(
            "values",
            &[
                ("conv", 1, 100, 10.0),
                ("conv", 1, 200, 50.0),
                ("conv", 2, 100, 20.0),
                ("conv", 2, 200, 52.0),
            ],
        );
        let mut r = Results::new(d.path());
        let t = one(claim("value", "fig4/conv", "", "paper = 55.0\n"), &mut r, 2);
        assert_eq!(t.verdict, JUDGED(Outcome::Inconclusive));
        assert!((t.rows[0].estimate.mean - 51.0).abs() < 1e-9);
        let t = one(
            claim("value", "fig4/conv@100", "", "paper = 100.0\ntol = 90.0\n"),
            &mut r,
            2,
        );
        assert!((t.rows[0].estimate.mean - 15.0).abs() < 1e-9);
        assert_eq!(t.verdict, JUDGED(Outcome::Inconclusive));
        let t = one(
            claim("value", "fig4/conv@mean", "", "paper = 33.0\n"),
            &mut r,
            2,
        );
        assert!((t.rows[0].estimate.mean - 33.0).abs() < 1e-9);
        let t = one(claim("value", "fig6/all", "", "paper = 55.0\n"), &mut r, 2);
        assert_eq!(t.verdict, Verdict::NotRun);
        assert!(t.missing.as_deref().unwrap().contains("fig6"));
        let t = one(
            claim("value", "fig4/memas", "", "paper = 55.0\n"),
            &mut r,
            2,
        );
        assert_eq!(t.verdict, Verdict::NotRun);

        // 30 seeds close to the paper: reproduced; the same mean, spread wider: not
        let tight: Vec<_> = (1..=30u64)
            .map(|s| ("conv", s, 100, 54.0 + (s % 3) as f64))
            .collect();
        let d = folder("values-tight", &tight);
        let t = one(
            claim("value", "fig4/conv", "", "paper = 55.5\n"),
            &mut Results::new(d.path()),
            10,
        );
        assert_eq!(t.verdict, Verdict::REPRODUCED, "{:?}", t.rows[0].test);
        let wide: Vec<_> = (1..=30u64)
            .map(|s| ("conv", s, 100, 55.0 + if s % 2 == 0 { 12.0 } else { -12.0 }))
            .collect();
        let d = folder("values-wide", &wide);
        let t = one(
            claim("value", "fig4/conv", "", "paper = 55.5\n"),
            &mut Results::new(d.path()),
            10,
        );
        assert_eq!(
            t.verdict,
            JUDGED(Outcome::Inconclusive),
            "{:?}",
            t.rows[0].test
        );
    }

    #[test]
    fn a_stated_size_is_tested_too() {
        // memas is 2.05 above conv, clearly: "about 2" holds, "about 9.1" does not
        let d = folder("size", &three_methods(12));
        let mut r = Results::new(d.path());
        let t = one(
            claim(
                "greater",
                "fig4/memas",
                "fig4/conv",
                "paper = 2.0\ntol = 1.0\n",
            ),
            &mut r,
            10,
        );
        assert_eq!(t.verdict, Verdict::REPRODUCED);
        let t = one(
            claim(
                "greater",
                "fig4/memas",
                "fig4/conv",
                "paper = 9.1\ntol = 3.0\n",
            ),
            &mut r,
            10,
        );
        assert_eq!(t.verdict, JUDGED(Outcome::Differs));
        assert_eq!(
            t.rows[0].test.outcome,
            Outcome::Reproduced,
            "the direction holds"
        );
        // `paper` without `tol` on a greater claim is the paper's figure, not a size claimed
        let t = one(
            claim("greater", "fig4/memas", "fig4/conv", "paper = 9.1\n"),
            &mut r,
            10,
        );
        assert_eq!(t.verdict, Verdict::REPRODUCED);
        assert!(parse("[[claim]]\nid = \"x\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\na = \"fig4/a\"\nb = \"fig4/b\"\ntol = 1.0\n").is_err());
    }

    #[test]
    fn pairs_zip_or_all() {
        let d = folder("pairs", &three_methods(12));
        let mut r = Results::new(d.path());
        // zip: memas − conv and ae − memas, in that order; all: four pairs
        let zip = one(
            claim(
                "greater",
                "[\"fig4/memas\", \"fig4/ae\"]",
                "[\"fig4/conv\", \"fig4/memas\"]",
                "pairs = \"zip\"\n",
            ),
            &mut r,
            10,
        );
        assert_eq!(zip.rows.len(), 2);
        assert!(
            (zip.rows[0].estimate.mean - 2.05).abs() < 1e-9,
            "{:?}",
            zip.rows[0]
        );
        // ae − memas per seed: +5 − 2.0 (even seeds) and −4 − 2.1 (odd)
        assert!((zip.rows[1].estimate.mean - (3.0 - 6.1) / 2.0).abs() < 1e-9);
        assert!(zip.rows[1].what.starts_with("fig4/ae − fig4/memas"));
        let all = one(
            claim(
                "greater",
                "[\"fig4/memas\", \"fig4/ae\"]",
                "[\"fig4/conv\", \"fig4/memas\"]",
                "",
            ),
            &mut r,
            10,
        );
        assert_eq!(all.rows.len(), 4);
        assert!(parse("[[claim]]\nid = \"x\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\na = [\"fig4/a\", \"fig4/c\"]\nb = \"fig4/b\"\npairs = \"zip\"\n").is_err());
    }

    #[test]
    fn one_run_is_one_result_however_many_claims_read_it() {
        let d = folder("same", &three_methods(12));
        // conv and conv-again have the same digests: one run under two names
        let digests: Vec<String> = (1..=12).map(|s| format!("d{s}")).collect();
        let summary = serde_json::json!({"methods": {
            "conv": {"digests": digests, "navigators": null},
            "conv-again": {"digests": digests, "navigators": null},
            "memas": {"digests": ["m"], "navigators": null},
        }});
        std::fs::write(
            d.path().join("fig4").join("summary.json"),
            summary.to_string(),
        )
        .unwrap();
        let mut csv = std::fs::read_to_string(d.path().join("fig4").join("blocks.csv")).unwrap();
        for (m, s, e, v) in three_methods(12) {
            if m == "conv" {
                csv.push_str(&format!("conv-again,{s},{e},{v}\n"));
            }
        }
        std::fs::write(d.path().join("fig4").join("blocks.csv"), csv).unwrap();
        // conv is 46.5 on average: "47.5 ± 3" holds on 12 seeds, "43.0 ± 3" does not
        let claims = vec![
            claim_as(
                "fig4-a",
                "value",
                "fig4/conv",
                "",
                "paper = 47.5\ntol = 3.0\n",
            ),
            claim_as(
                "fig4-b",
                "value",
                "fig4/conv-again",
                "",
                "paper = 43.0\ntol = 3.0\n",
            ),
            claim_as("fig4-c", "greater", "fig4/memas", "fig4/conv", ""),
            claim_as("fig4-d", "close", "fig4/memas", "fig4/conv", "tol = 3.0\n"),
        ];
        let t = test(&claims, &mut Results::new(d.path()), 10);
        assert_eq!(t[0].verdict, Verdict::REPRODUCED);
        assert_eq!(t[1].verdict, JUDGED(Outcome::Inconclusive));
        assert_eq!(t[0].same_as, None);
        assert_eq!(t[1].same_as.as_deref(), Some("fig4-a"));
        assert_eq!(t[0].same_runs, vec!["fig4-b".to_string()]);
        // the group counts once, at its weakest, whatever the order of the file
        assert_eq!(t[0].counted_verdict, JUDGED(Outcome::Inconclusive));
        // another kind on the same runs is another test, counted
        assert_eq!(
            (t[2].same_as.as_deref(), t[3].same_as.as_deref()),
            (None, None)
        );
        let (c, _) = counts(&t);
        assert_eq!((c.counted, c.same_evidence, c.reproduced), (3, 1, 2));
        assert_eq!(c.inconclusive, 1);
        // the duplicate is outside the family Holm corrects
        assert!(t[1].holm_p.is_none() && t[0].holm_p.is_some());
        let swapped = vec![claims[1].clone(), claims[0].clone()];
        let t = test(&swapped, &mut Results::new(d.path()), 10);
        assert_eq!(t[0].counted_verdict, JUDGED(Outcome::Inconclusive));
        assert_eq!(counts(&t).0.reproduced, 0);
        // a different read of the same runs is not the same evidence
        let at = claim_as("fig4-e", "value", "fig4/conv@mean", "", "paper = 47.5\n");
        let t = test(&[claims[0].clone(), at], &mut Results::new(d.path()), 10);
        assert_eq!(t[1].same_as, None);
    }

    #[test]
    fn counts_leave_out_other_readings_and_bound_chance() {
        let d = folder("counts", &three_methods(12));
        let claims = parse(concat!(
            "[[claim]]\nid = \"fig4-a\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\n",
            "a = \"fig4/memas\"\nb = \"fig4/conv\"\n",
            "[[claim]]\nid = \"fig4-b\"\nsource = \"s\"\ntext = \"t\"\nkind = \"value\"\n",
            "a = \"fig4/conv\"\npaper = 47.5\n",
            "[[claim]]\nid = \"fig4-c\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\n",
            "a = \"fig4/ae\"\nb = \"fig4/conv\"\nalternative_of = \"fig4-a\"\n",
            "[[claim]]\nid = \"fig6-d\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\n",
            "a = \"fig6/dl\"\nb = \"fig6/all\"\n",
        ))
        .unwrap();
        let t = test(&claims, &mut Results::new(d.path()), 10);
        let (c, chance) = counts(&t);
        assert_eq!(
            (c.counted, c.alternatives, c.not_run, c.judged),
            (3, 1, 1, 2)
        );
        assert_eq!(c.reproduced, 2);
        // one direction (2.5 %) and one equivalence (5 %)
        assert!((chance - 0.075).abs() < 1e-12, "{chance}");
        assert!(t[2].holm_p.is_none() && t[3].holm_p.is_none());
        assert!(t[0].reproduced_after_holm() && t[1].reproduced_after_holm());
        // an alternative names a claim above it
        assert!(parse("[[claim]]\nid = \"x\"\nsource = \"s\"\ntext = \"t\"\nkind = \"greater\"\na = \"fig4/a\"\nb = \"fig4/b\"\nalternative_of = \"nope\"\n").is_err());
    }

    #[test]
    fn no_interval_is_not_a_pass() {
        // a summary of an older build: Table 3's means only
        let d = Scratch(
            std::env::temp_dir().join(format!("memas-claims-scalar-{}", std::process::id())),
        );
        std::fs::create_dir_all(d.path().join("table3")).unwrap();
        let s = serde_json::json!({"methods": {
            "all": {"prediction_per_navigator": {"mt_s": [1.0, 2.0, 3.0]}},
            "dl": {"prediction_per_navigator": {"mt_s": [0.1, 0.2, 0.3]}},
        }});
        std::fs::write(d.path().join("table3").join("summary.json"), s.to_string()).unwrap();
        let c = claim_as("table3-t", "greater", "table3/all.mt", "table3/dl.mt", "");
        let t = one(c.clone(), &mut Results::new(d.path()), 10);
        assert_eq!(t.verdict, JUDGED(Outcome::NoInterval));
        assert!((t.rows[0].estimate.mean - 1.8).abs() < 1e-9);
        // this build's summaries: per seed, paired
        let s = serde_json::json!({"methods": {
            "all": {"seeds": [1, 2, 3], "prediction_by_seed": {"mt_s": [[1.0, 2.0], [1.5, 2.0], [1.2, 2.2]]}},
            "dl": {"seeds": [1, 2, 3], "prediction_by_seed": {"mt_s": [[0.1, 0.2], [0.2, 0.2], [0.1, 0.3]]}},
        }});
        std::fs::write(d.path().join("table3").join("summary.json"), s.to_string()).unwrap();
        let t = one(c, &mut Results::new(d.path()), 3);
        assert_eq!(t.rows[0].how, How::Paired);
        assert_eq!(t.verdict, Verdict::REPRODUCED, "{:?}", t.rows[0]);
        let k = claim_as(
            "table3-k",
            "greater",
            "table3/all.mt[1]",
            "table3/all.mt[0]",
            "",
        );
        let t = one(k, &mut Results::new(d.path()), 3);
        assert!((t.rows[0].estimate.mean - (1.0 + 0.5 + 1.0) / 3.0).abs() < 1e-9);
    }

    #[test]
    fn two_experiments_are_compared_by_welch() {
        let d = folder("welch", &three_methods(12));
        std::fs::create_dir_all(d.path().join("fig5")).unwrap();
        let mut csv = String::from("method,seed,block_end,success\n");
        for s in 1..=12u64 {
            csv.push_str(&format!("conv,{s},100,{}\n", 20.0 + (s % 4) as f64));
        }
        std::fs::write(d.path().join("fig5").join("blocks.csv"), csv).unwrap();
        let t = one(
            claim_as("fig5-t", "greater", "fig4/conv", "fig5/conv", ""),
            &mut Results::new(d.path()),
            10,
        );
        assert_eq!(t.rows[0].how, How::Welch);
        assert_eq!(t.verdict, Verdict::REPRODUCED);
    }

    /// The 30-seed reproduction stored in docs/results/paper: the claims whose evidence is
    /// strong stay reproduced under these rules (BP over Conv by 18 points, paired).
    #[test]
    fn strong_evidence_stays_reproduced_on_the_stored_30_seeds() {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/paper");
        let claims = parse(CLAIMS).unwrap();
        let t = test(&claims, &mut Results::new(&out), 10);
        let by = |id: &str| t.iter().find(|t| t.claim.id == id).unwrap();
        let bp = by("fig5-bp");
        assert_eq!(bp.verdict, Verdict::REPRODUCED, "{:?}", bp.rows);
        assert!(bp.rows[0].estimate.mean > 15.0 && bp.rows[0].estimate.n == 30);
        assert!(bp.reproduced_after_holm());
        assert_eq!(by("fig4-demonstrations-help").verdict, Verdict::REPRODUCED);
        // and a mean difference that is not clear of chance is not
        assert_ne!(by("fig4-memas-best-end").verdict, Verdict::REPRODUCED);
    }
}
