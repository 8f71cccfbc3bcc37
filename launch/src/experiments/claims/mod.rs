//! The paper's claims, kept as data (`launch/paper/claims.toml`), and their test against the
//! results of `memas reproduce`: each claim names quantities of our runs (`fig4/memas`,
//! `table2/s-h2@mean`, `table3/dl.pt`), and says what the paper found of them. The rules that
//! judge them are [`crate::experiments::verdicts`]'.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::experiments::verdicts::{self, Estimate, Outcome, Test, ALPHA};
use crate::Failure;

mod read;

pub use read::Results;
use read::{difference, name, scalar, values, Ours, Quantity};

/// The claims of the paper this build checks.
pub const CLAIMS: &str = include_str!("../../../paper/claims.toml");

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
mod tests;
