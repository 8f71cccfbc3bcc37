//! The paper's claims, kept as data (`launch/paper/claims.toml`), and their test against the
//! results of `memas reproduce`: each claim names quantities of our runs (`fig4/memas`,
//! `table2/s-h2@mean`, `table3/dl.pt`), and says what the paper found of them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::stats::summarize;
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

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClaimDef {
    id: String,
    source: String,
    text: String,
    kind: Kind,
    a: OneOrMany,
    b: Option<OneOrMany>,
    paper: Option<f64>,
    tol: Option<f64>,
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
    /// The paper's value (`value`) or difference (`greater`, `close`), when it gives one.
    pub paper: Option<f64>,
    pub tol: f64,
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
    let mut out = Vec::new();
    for d in f.claim {
        let b = d.b.as_ref().map(OneOrMany::list).unwrap_or_default();
        let bad = |why: &str| Failure::Config(format!("claims: claim `{}`: {why}", d.id));
        match d.kind {
            Kind::Value if d.paper.is_none() || !b.is_empty() => {
                return Err(bad("a `value` claim needs `paper` and no `b`"))
            }
            Kind::Greater | Kind::Close if b.is_empty() => {
                return Err(bad("a `greater` or `close` claim needs `b`"))
            }
            Kind::Close if d.tol.is_none() => return Err(bad("a `close` claim needs `tol`")),
            _ => {}
        }
        for q in d.a.list().iter().chain(&b) {
            Quantity::parse(q).map_err(|e| bad(&e))?;
        }
        out.push(Claim {
            tol: d.tol.unwrap_or(3.0),
            a: d.a.list(),
            b,
            id: d.id,
            source: d.source,
            text: d.text,
            kind: d.kind,
            paper: d.paper,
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

/// Our value of a quantity: one per seed, or one number (Table 3's means).
#[derive(Debug, Clone)]
enum Ours {
    Seeds(BTreeMap<u64, f64>),
    Scalar(f64),
}

/// A claim's comparison, one row per (a, b) pair (or per `a` of a `value` claim).
#[derive(Debug, Clone)]
pub struct Row {
    pub what: String,
    pub ours: f64,
    /// The 95 % half-width of `ours`, when it has one.
    pub ci95: Option<f64>,
    /// The difference is over seeds paired within one experiment.
    pub paired: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Reproduced,
    /// Ours points the paper's way, but not clear of chance (or, for a value, within `tol`).
    Partly,
    NotReproduced,
    NotRun,
}

impl Verdict {
    pub fn text(self, kind: Kind) -> &'static str {
        match (self, kind) {
            (Verdict::Reproduced, Kind::Value) => "reproduced (in our 95 % interval)",
            (Verdict::Reproduced, _) => "reproduced",
            (Verdict::Partly, Kind::Value) => "close (within tolerance)",
            (Verdict::Partly, _) => "in the means only",
            (Verdict::NotReproduced, Kind::Value) => "differs",
            (Verdict::NotReproduced, _) => "not reproduced",
            (Verdict::NotRun, _) => "not run",
        }
    }
}

/// A claim tested.
#[derive(Debug, Clone)]
pub struct Tested {
    pub claim: Claim,
    pub rows: Vec<Row>,
    pub verdict: Verdict,
    /// Why it could not be tested, for `NotRun`.
    pub missing: Option<String>,
}

/// An experiment's success rates: per (method, seed) each block's (end, success %).
type Curves = BTreeMap<(String, u64), Vec<(usize, f64)>>;

/// The results of a reproduction folder, read on demand: per experiment its `blocks.csv`
/// (success per seed and block) and `summary.json`.
pub struct Results {
    out: PathBuf,
    blocks: BTreeMap<String, Option<Curves>>,
}

impl Results {
    pub fn new(out: &Path) -> Results {
        Results {
            out: out.to_path_buf(),
            blocks: BTreeMap::new(),
        }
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

    fn read(&mut self, q: &Quantity) -> Result<Ours, String> {
        if let Read::Cost(field, k) = &q.read {
            let path = self.out.join(&q.experiment).join("summary.json");
            let s = crate::output::read_json(&path)
                .ok_or_else(|| format!("{} has no summary.json", q.experiment))?;
            let v: Vec<f64> = s["methods"][&q.method]["prediction_per_navigator"][field]
                .as_array()
                .ok_or_else(|| format!("{}/{} has no {field}", q.experiment, q.method))?
                .iter()
                .filter_map(|x| x.as_f64())
                .collect();
            return match k {
                Some(k) => v
                    .get(*k)
                    .copied()
                    .map(Ours::Scalar)
                    .ok_or_else(|| format!("{}/{}: no navigator {k}", q.experiment, q.method)),
                None => Ok(Ours::Scalar(summarize(&v).mean)),
            };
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

/// a − b: paired over seeds within one experiment, else the difference of the means with the
/// intervals added in quadrature.
fn difference(qa: &Quantity, a: &Ours, qb: &Quantity, b: &Ours) -> (f64, Option<f64>, bool) {
    match (a, b) {
        (Ours::Seeds(x), Ours::Seeds(y))
            if qa.experiment == qb.experiment && x.keys().eq(y.keys()) =>
        {
            let d: Vec<f64> = x.iter().map(|(s, v)| v - y[s]).collect();
            let s = summarize(&d);
            (s.mean, Some(s.ci95), true)
        }
        (Ours::Seeds(x), Ours::Seeds(y)) => {
            let (sx, sy) = (
                summarize(&x.values().copied().collect::<Vec<_>>()),
                summarize(&y.values().copied().collect::<Vec<_>>()),
            );
            (
                sx.mean - sy.mean,
                Some((sx.ci95.powi(2) + sy.ci95.powi(2)).sqrt()),
                false,
            )
        }
        _ => (value(a).0 - value(b).0, None, false),
    }
}

fn value(o: &Ours) -> (f64, Option<f64>) {
    match o {
        Ours::Seeds(x) => {
            let s = summarize(&x.values().copied().collect::<Vec<_>>());
            (s.mean, Some(s.ci95))
        }
        Ours::Scalar(v) => (*v, None),
    }
}

/// Test every claim against the results in `r`.
pub fn test(claims: &[Claim], r: &mut Results) -> Vec<Tested> {
    claims.iter().map(|c| test_one(c, r)).collect()
}

fn test_one(c: &Claim, r: &mut Results) -> Tested {
    let parse = |q: &String| Quantity::parse(q).expect("checked by parse");
    let read = |q: &Quantity, r: &mut Results| r.read(q);
    let not_run = |why: String| Tested {
        claim: c.clone(),
        rows: Vec::new(),
        verdict: Verdict::NotRun,
        missing: Some(why),
    };
    let mut rows = Vec::new();
    let mut verdicts = Vec::new();
    for qa in c.a.iter().map(parse) {
        let a = match read(&qa, r) {
            Ok(a) => a,
            Err(e) => return not_run(e),
        };
        if c.kind == Kind::Value {
            let (ours, ci) = value(&a);
            let off = (ours - c.paper.expect("checked by parse")).abs();
            verdicts.push(if ci.is_some_and(|ci| off <= ci) {
                Verdict::Reproduced
            } else if off <= c.tol {
                Verdict::Partly
            } else {
                Verdict::NotReproduced
            });
            rows.push(Row {
                what: name(&qa),
                ours,
                ci95: ci,
                paired: false,
            });
            continue;
        }
        for qb in c.b.iter().map(parse) {
            let b = match read(&qb, r) {
                Ok(b) => b,
                Err(e) => return not_run(e),
            };
            let (d, ci, paired) = difference(&qa, &a, &qb, &b);
            let lo_hi = ci.map(|ci| (d - ci, d + ci));
            verdicts.push(match c.kind {
                Kind::Greater => match lo_hi {
                    Some((lo, _)) if lo > 0.0 => Verdict::Reproduced,
                    None if d > 0.0 => Verdict::Reproduced,
                    _ if d > 0.0 => Verdict::Partly,
                    _ => Verdict::NotReproduced,
                },
                _ => match lo_hi {
                    Some((lo, hi)) if lo >= -c.tol && hi <= c.tol => Verdict::Reproduced,
                    None if d.abs() <= c.tol => Verdict::Reproduced,
                    _ if d.abs() <= c.tol => Verdict::Partly,
                    _ => Verdict::NotReproduced,
                },
            });
            rows.push(Row {
                what: format!("{} − {}", name(&qa), name(&qb)),
                ours: d,
                ci95: ci,
                paired,
            });
        }
    }
    // the claim holds as far as its weakest comparison
    let verdict = if verdicts.iter().all(|v| *v == Verdict::Reproduced) {
        Verdict::Reproduced
    } else if verdicts.contains(&Verdict::NotReproduced) {
        Verdict::NotReproduced
    } else {
        Verdict::Partly
    };
    Tested {
        claim: c.clone(),
        rows,
        verdict,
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
        let b = if b.is_empty() {
            String::new()
        } else {
            format!("b = \"{b}\"\n")
        };
        parse(&format!(
            "[[claim]]\nid = \"fig4-t\"\nsource = \"s\"\ntext = \"t\"\nkind = \"{kind}\"\na = \"{a}\"\n{b}{extra}"
        ))
        .unwrap()
        .remove(0)
    }

    #[test]
    fn greater_is_paired_over_seeds_and_needs_the_interval_clear_of_zero() {
        // memas beats conv by 2 ± small on every seed; ae beats conv only on average
        let mut rows = Vec::new();
        for s in 1..=10u64 {
            let base = 40.0 + s as f64;
            rows.push(("conv", s, 100, base));
            rows.push(("memas", s, 100, base + 2.0 + (s % 2) as f64 * 0.1));
            rows.push(("ae", s, 100, base + if s % 2 == 0 { 5.0 } else { -4.0 }));
        }
        let d = folder("greater", &rows);
        let mut r = Results::new(d.path());
        let t = test(&[claim("greater", "fig4/memas", "fig4/conv", "")], &mut r);
        assert_eq!(t[0].verdict, Verdict::Reproduced);
        assert!(t[0].rows[0].paired && (t[0].rows[0].ours - 2.05).abs() < 1e-9);
        let t = test(&[claim("greater", "fig4/ae", "fig4/conv", "")], &mut r);
        assert_eq!(t[0].verdict, Verdict::Partly, "{:?}", t[0].rows);
        let t = test(&[claim("greater", "fig4/conv", "fig4/memas", "")], &mut r);
        assert_eq!(t[0].verdict, Verdict::NotReproduced);
        let t = test(
            &[claim("close", "fig4/memas", "fig4/conv", "tol = 2.5\n")],
            &mut r,
        );
        assert_eq!(t[0].verdict, Verdict::Reproduced, "{:?}", t[0].rows);
        let t = test(
            &[claim("close", "fig4/memas", "fig4/conv", "tol = 1.0\n")],
            &mut r,
        );
        assert_eq!(t[0].verdict, Verdict::NotReproduced);
    }

    #[test]
    fn values_blocks_and_missing_experiments() {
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
        // at the end 51 ± 12.7 (two seeds: t = 12.7, s.d. √2); at mission 100 15 ± 63.5
        let t = test(&[claim("value", "fig4/conv", "", "paper = 55.0\n")], &mut r);
        assert_eq!(t[0].verdict, Verdict::Reproduced);
        assert!((t[0].rows[0].ours - 51.0).abs() < 1e-9);
        let t = test(
            &[claim(
                "value",
                "fig4/conv@100",
                "",
                "paper = 100.0\ntol = 90.0\n",
            )],
            &mut r,
        );
        assert!((t[0].rows[0].ours - 15.0).abs() < 1e-9);
        assert_eq!(t[0].verdict, Verdict::Partly);
        let t = test(
            &[claim("value", "fig4/conv@mean", "", "paper = 33.0\n")],
            &mut r,
        );
        assert!((t[0].rows[0].ours - 33.0).abs() < 1e-9);
        let t = test(&[claim("value", "fig6/all", "", "paper = 55.0\n")], &mut r);
        assert_eq!(t[0].verdict, Verdict::NotRun);
        assert!(t[0].missing.as_deref().unwrap().contains("fig6"));
        let t = test(
            &[claim("value", "fig4/memas", "", "paper = 55.0\n")],
            &mut r,
        );
        assert_eq!(t[0].verdict, Verdict::NotRun);
    }
}
