//! The claims read and judged on small folders made for each case, and on the stored 30
//! seeds.

use std::path::{Path, PathBuf};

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
    let d =
        Scratch(std::env::temp_dir().join(format!("memas-claims-{name}-{}", std::process::id())));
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
    let d =
        Scratch(std::env::temp_dir().join(format!("memas-claims-scalar-{}", std::process::id())));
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
