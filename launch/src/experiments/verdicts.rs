//! The rules a claim of the paper is judged by, as a referee would read them: a direction
//! needs its 95 % interval clear of zero, a magnitude needs an equivalence test (TOST) against
//! the paper's figure, both need `min_seeds` seeds, and a family of claims is corrected for
//! multiplicity (Holm). Pure functions of numbers; [`crate::experiments::claims`] reads the runs, and
//! `docs/results/paper.md` explains the rules in plain words with their formulas.
//!
//! A wider interval can only make a verdict less certain: every "reproduced" below needs an
//! interval inside a fixed region, so widening it can turn "reproduced" into "inconclusive",
//! never the reverse.

use crate::report::stats::{summarize, t_quantile, t_upper_tail};

/// The level of every test: 5 %.
pub const ALPHA: f64 = 0.05;

/// The fewest seeds a claim is judged on by default (`memas reproduce --min-seeds`).
pub const DEFAULT_MIN_SEEDS: usize = 10;

/// An estimate of a mean or of a difference of means, with its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub mean: f64,
    pub se: f64,
    /// Degrees of freedom of its t distribution (Welch's, fractional, for two samples).
    pub df: f64,
    /// Seeds it rests on (the smaller sample, for two).
    pub n: usize,
}

impl Estimate {
    /// The mean of one sample: a quantity per seed, or a difference paired over seeds.
    pub fn one(xs: &[f64]) -> Estimate {
        let n = xs.len();
        if n < 2 {
            let mean = xs.first().copied().unwrap_or(f64::NAN);
            return Estimate {
                mean,
                se: f64::NAN,
                df: 0.0,
                n,
            };
        }
        let s = summarize(xs);
        Estimate {
            mean: s.mean,
            se: s.sd / (n as f64).sqrt(),
            df: (n - 1) as f64,
            n,
        }
    }

    /// The difference of the means of two independent samples, x − y, with Welch's standard
    /// error and Welch–Satterthwaite degrees of freedom.
    pub fn welch(x: &[f64], y: &[f64]) -> Estimate {
        let n = x.len().min(y.len());
        if n < 2 {
            let mean = Estimate::one(x).mean - Estimate::one(y).mean;
            return Estimate {
                mean,
                se: f64::NAN,
                df: 0.0,
                n,
            };
        }
        let (sx, sy) = (summarize(x), summarize(y));
        let (ax, ay) = (
            sx.sd.powi(2) / x.len() as f64,
            sy.sd.powi(2) / y.len() as f64,
        );
        let se2 = ax + ay;
        let df = if se2 > 0.0 {
            se2 * se2 / (ax * ax / (x.len() - 1) as f64 + ay * ay / (y.len() - 1) as f64)
        } else {
            (x.len() + y.len() - 2) as f64
        };
        Estimate {
            mean: sx.mean - sy.mean,
            se: se2.sqrt(),
            df,
            n,
        }
    }

    /// The two-sided interval at `level` (0.95, 0.90): mean ± t((1 + level)/2, df)·se.
    pub fn interval(&self, level: f64) -> (f64, f64) {
        let h = if self.se == 0.0 {
            0.0
        } else {
            t_quantile((1.0 + level) / 2.0, self.df) * self.se
        };
        (self.mean - h, self.mean + h)
    }

    /// The one-sided p-value of "the true value is at most x": P(T ≥ (mean − x)/se).
    fn p_above(&self, x: f64) -> f64 {
        if self.se == 0.0 {
            return if self.mean > x { 0.0 } else { 1.0 };
        }
        t_upper_tail((self.mean - x) / self.se, self.df)
    }

    /// The one-sided p-value of "the true value is at least x": P(T ≤ (mean − x)/se).
    fn p_below(&self, x: f64) -> f64 {
        if self.se == 0.0 {
            return if self.mean < x { 0.0 } else { 1.0 };
        }
        t_upper_tail((x - self.mean) / self.se, self.df)
    }
}

/// What one test concludes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Reproduced,
    /// A direction whose 95 % interval lies at or below zero.
    NotReproduced,
    /// A magnitude whose 90 % interval lies wholly outside the paper's figure ± tolerance.
    Differs,
    /// Neither: the interval straddles the line.
    Inconclusive,
    /// Fewer seeds than the rules ask for (the seeds there were).
    TooFewSeeds(usize),
    /// A single number, no interval: never counted as reproduced.
    NoInterval,
}

impl Outcome {
    pub fn text(self) -> String {
        match self {
            Outcome::Reproduced => "reproduced".into(),
            Outcome::NotReproduced => "not reproduced".into(),
            Outcome::Differs => "differs".into(),
            Outcome::Inconclusive => "inconclusive".into(),
            Outcome::TooFewSeeds(n) => format!("too few seeds ({n})"),
            Outcome::NoInterval => "no interval".into(),
        }
    }
}

/// One test of a comparison: its outcome, its p-value (small when the claim holds: the
/// outcome is "reproduced" exactly when `p` ≤ [`ALPHA`]), the interval it read, and the most
/// often it could say "reproduced" were the claim false.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    pub outcome: Outcome,
    pub p: Option<f64>,
    pub level: f64,
    pub lo: f64,
    pub hi: f64,
    pub false_pass: f64,
}

fn unjudged(e: &Estimate, min_seeds: usize, level: f64) -> Option<Test> {
    let outcome = if e.n < min_seeds.max(2) {
        Outcome::TooFewSeeds(e.n)
    } else if !e.se.is_finite() {
        Outcome::NoInterval
    } else {
        return None;
    };
    Some(Test {
        outcome,
        p: None,
        level,
        lo: f64::NAN,
        hi: f64::NAN,
        false_pass: 0.0,
    })
}

/// "Greater than zero": reproduced when the 95 % interval lies above 0, not reproduced when
/// it lies at or below 0. Decided on p-values, so that verdict and p never disagree at the
/// line: its p is twice the one-sided one, reproduced exactly when p ≤ 0.05 (the interval
/// clears 0), not reproduced when twice the reverse one-sided p is ≤ 0.05. Were the truth 0
/// or less, it passes at most 2.5 % of the time. All seeds equal (se = 0) is read as the
/// interval of width 0 it is: reproduced when positive.
pub fn direction(e: &Estimate, min_seeds: usize) -> Test {
    let level = 1.0 - ALPHA;
    if let Some(t) = unjudged(e, min_seeds, level) {
        return t;
    }
    let p = (2.0 * e.p_above(0.0)).min(1.0);
    let below = 2.0 * e.p_below(0.0) <= ALPHA || (e.se == 0.0 && e.mean <= 0.0);
    decided(
        e,
        level,
        p,
        below.then_some(Outcome::NotReproduced),
        ALPHA / 2.0,
    )
}

/// A test decided on its p-value: reproduced when `p` ≤ [`ALPHA`], else `negative` when the
/// reverse test rejects, else inconclusive; with the interval at `level` for the report.
fn decided(e: &Estimate, level: f64, p: f64, negative: Option<Outcome>, false_pass: f64) -> Test {
    let (lo, hi) = e.interval(level);
    let outcome = if p <= ALPHA {
        Outcome::Reproduced
    } else {
        negative.unwrap_or(Outcome::Inconclusive)
    };
    Test {
        outcome,
        p: Some(p),
        level,
        lo,
        hi,
        false_pass,
    }
}

/// "About `target`, within ± `tol`": two one-sided tests at 5 % (TOST), i.e. the 90 %
/// interval. Reproduced when it lies within [target − tol, target + tol] — exactly when p,
/// the larger of the two one-sided p-values, is ≤ 0.05 — differs when it lies wholly
/// outside (the reverse one-sided test at 5 % rejects "inside" on one side), else
/// inconclusive. Were the truth outside the band, it passes at most 5 % of the time.
pub fn equivalence(e: &Estimate, target: f64, tol: f64, min_seeds: usize) -> Test {
    let level = 1.0 - 2.0 * ALPHA;
    if let Some(t) = unjudged(e, min_seeds, level) {
        return t;
    }
    let (low, high) = (target - tol, target + tol);
    // H0: true ≤ low, rejected when the mean is clearly above it; H0: true ≥ high
    let p = e.p_above(low).max(e.p_below(high));
    let outside = e.p_above(high) <= ALPHA || e.p_below(low) <= ALPHA;
    decided(e, level, p, outside.then_some(Outcome::Differs), ALPHA)
}

/// A claim that holds only when each of its tests does (an intersection–union test): too
/// few seeds or no interval anywhere decides; otherwise reproduced when all are, the first
/// negative one when any is, else inconclusive. Its p is the largest, its false-pass bound
/// the largest of its tests'.
pub fn all_of(tests: &[Test]) -> (Outcome, Option<f64>, f64) {
    let few = tests
        .iter()
        .filter_map(|t| match t.outcome {
            Outcome::TooFewSeeds(n) => Some(n),
            _ => None,
        })
        .min();
    let p = tests
        .iter()
        .map(|t| t.p)
        .try_fold(0.0f64, |m, p| p.map(|p| m.max(p)));
    let bound = tests.iter().map(|t| t.false_pass).fold(0.0, f64::max);
    let outcome = if let Some(n) = few {
        Outcome::TooFewSeeds(n)
    } else if tests.is_empty() || tests.iter().any(|t| t.outcome == Outcome::NoInterval) {
        Outcome::NoInterval
    } else if tests.iter().all(|t| t.outcome == Outcome::Reproduced) {
        Outcome::Reproduced
    } else if let Some(t) = tests
        .iter()
        .find(|t| matches!(t.outcome, Outcome::NotReproduced | Outcome::Differs))
    {
        t.outcome
    } else {
        Outcome::Inconclusive
    };
    match outcome {
        Outcome::TooFewSeeds(_) | Outcome::NoInterval => (outcome, None, 0.0),
        _ => (outcome, p, bound),
    }
}

/// Holm's step-down adjustment of a family of p-values (`None` stays `None` and is not part
/// of the family): the i-th smallest of m becomes max over j ≤ i of min(1, (m − j + 1)·p_j).
pub fn holm(ps: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut order: Vec<(usize, f64)> = ps
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.map(|p| (i, p)))
        .collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let m = order.len();
    let mut out = vec![None; ps.len()];
    let mut running = 0.0f64;
    for (j, (i, p)) in order.into_iter().enumerate() {
        running = running.max(((m - j) as f64 * p).min(1.0));
        out[i] = Some(running);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// n values with mean `m` and sample standard deviation exactly `sd` (n even).
    fn sample(n: usize, m: f64, sd: f64) -> Vec<f64> {
        // ±a alternately: variance n a² / (n − 1)
        let a = sd * ((n - 1) as f64 / n as f64).sqrt();
        (0..n)
            .map(|i| m + if i % 2 == 0 { a } else { -a })
            .collect()
    }

    #[test]
    fn one_seed_is_never_evidence() {
        let e = Estimate::one(&[12.0]);
        assert_eq!(direction(&e, 1).outcome, Outcome::TooFewSeeds(1));
        assert_eq!(
            equivalence(&e, 12.0, 3.0, 1).outcome,
            Outcome::TooFewSeeds(1)
        );
        let e = Estimate::one(&sample(8, 5.0, 1.0));
        assert_eq!(direction(&e, 10).outcome, Outcome::TooFewSeeds(8));
        assert_eq!(direction(&e, 8).outcome, Outcome::Reproduced);
        assert_eq!(Estimate::welch(&[1.0], &[0.0, 2.0]).n, 1);
    }

    #[test]
    fn a_direction_needs_its_interval_clear_of_zero() {
        // mean 1, se 1/√30·sd: t = 1 / (sd/√30)
        let clear = Estimate::one(&sample(30, 1.0, 1.0));
        let t = direction(&clear, 10);
        assert_eq!(t.outcome, Outcome::Reproduced);
        assert!(t.lo > 0.0 && t.p.unwrap() < ALPHA);
        let wide = Estimate::one(&sample(30, 1.0, 4.0));
        let t = direction(&wide, 10);
        assert_eq!(t.outcome, Outcome::Inconclusive);
        assert!(t.lo < 0.0 && t.hi > 0.0 && t.p.unwrap() > ALPHA);
        let below = Estimate::one(&sample(30, -1.0, 1.0));
        assert_eq!(direction(&below, 10).outcome, Outcome::NotReproduced);
        // the edge: a 95 % interval touching 0 from above is a p of 0.05; just above it,
        // reproduced, just below, inconclusive, and the verdict follows p
        let sd = 1.0;
        let n = 30;
        let m = t_quantile(0.975, 29.0) * sd / (n as f64).sqrt();
        let edge = Estimate::one(&sample(n, m, sd));
        assert!((direction(&edge, 10).p.unwrap() - 0.05).abs() < 1e-9);
        for (dm, want) in [(1e-6, Outcome::Reproduced), (-1e-6, Outcome::Inconclusive)] {
            let t = direction(&Estimate::one(&sample(n, m + dm, sd)), 10);
            assert_eq!(t.outcome, want, "{dm}");
            assert_eq!(t.p.unwrap() <= ALPHA, want == Outcome::Reproduced);
        }
        // and the interval's upper end on 0 from below: not reproduced just past it
        let t = direction(&Estimate::one(&sample(n, -m - 1e-6, sd)), 10);
        assert_eq!(t.outcome, Outcome::NotReproduced);
        let t = direction(&Estimate::one(&sample(n, -m + 1e-6, sd)), 10);
        assert_eq!(t.outcome, Outcome::Inconclusive);
        // every seed the same: an interval of width 0
        let same = Estimate::one(&[2.0; 12]);
        assert_eq!(direction(&same, 10).outcome, Outcome::Reproduced);
        assert_eq!(direction(&same, 10).p, Some(0.0));
    }

    #[test]
    fn tost_at_its_edges() {
        // the 90 % interval is mean ± t(0.95, 29)·se; put its ends exactly on the band
        let n = 30;
        let sd = 2.0;
        let h = t_quantile(0.95, 29.0) * sd / (n as f64).sqrt();
        let (target, tol) = (55.0, 3.0);
        // upper end on target + tol: p = 0.05; a hair inside, reproduced; a hair outside,
        // inconclusive (neither inside nor wholly outside); the verdict follows p
        let e = Estimate::one(&sample(n, target + tol - h, sd));
        assert!((equivalence(&e, target, tol, 10).p.unwrap() - 0.05).abs() < 1e-9);
        for (dm, want) in [(-1e-6, Outcome::Reproduced), (1e-6, Outcome::Inconclusive)] {
            let e = Estimate::one(&sample(n, target + tol - h + dm, sd));
            let t = equivalence(&e, target, tol, 10);
            assert_eq!(t.outcome, want, "{dm}");
            assert_eq!(t.p.unwrap() <= ALPHA, want == Outcome::Reproduced);
        }
        // and the lower end on target − tol
        let e = Estimate::one(&sample(n, target - tol + h + 1e-6, sd));
        assert_eq!(
            equivalence(&e, target, tol, 10).outcome,
            Outcome::Reproduced
        );
        let e = Estimate::one(&sample(n, target - tol + h - 1e-6, sd));
        assert_eq!(
            equivalence(&e, target, tol, 10).outcome,
            Outcome::Inconclusive
        );
        // the lower end just above target + tol: differs
        let e = Estimate::one(&sample(n, target + tol + h + 1e-6, sd));
        assert_eq!(equivalence(&e, target, tol, 10).outcome, Outcome::Differs);
        // and below the band
        let e = Estimate::one(&sample(n, target - tol - h - 1e-6, sd));
        assert_eq!(equivalence(&e, target, tol, 10).outcome, Outcome::Differs);
        // the paper's figure inside a wide interval is not a reproduction
        let e = Estimate::one(&sample(n, target, 20.0));
        assert_eq!(
            equivalence(&e, target, tol, 10).outcome,
            Outcome::Inconclusive
        );
    }

    #[test]
    fn a_wider_interval_never_makes_a_verdict_more_certain() {
        for &m in &[50.0, 53.0, 55.0, 57.5, 59.0] {
            let mut was_reproduced = true;
            for k in 1..60 {
                let sd = k as f64 * 0.25;
                let o = equivalence(&Estimate::one(&sample(30, m, sd)), 55.0, 3.0, 10).outcome;
                assert!(
                    was_reproduced || o != Outcome::Reproduced,
                    "mean {m}, sd {sd}: reproduced only once the interval widened"
                );
                was_reproduced &= o == Outcome::Reproduced;
            }
            let narrow = direction(&Estimate::one(&sample(30, m - 55.0, 1.0)), 10).outcome;
            let wide = direction(&Estimate::one(&sample(30, m - 55.0, 50.0)), 10).outcome;
            assert!(narrow == Outcome::Reproduced || wide != Outcome::Reproduced);
        }
    }

    #[test]
    fn welch_matches_a_worked_example() {
        // x: mean 20, var 4, n 10; y: mean 18, var 16, n 20 → se² = 0.4 + 0.8 = 1.2,
        // df = 1.44 / (0.16/9 + 0.64/19) = 27.97…
        let x = sample(10, 20.0, 2.0);
        let y = sample(20, 18.0, 4.0);
        let e = Estimate::welch(&x, &y);
        assert!((e.mean - 2.0).abs() < 1e-12);
        assert!((e.se - 1.2f64.sqrt()).abs() < 1e-12);
        assert!((e.df - 1.44 / (0.16 / 9.0 + 0.64 / 19.0)).abs() < 1e-9);
        assert_eq!(e.n, 10);
    }

    #[test]
    fn claims_of_several_tests_and_holm() {
        let pass = direction(&Estimate::one(&sample(30, 1.0, 1.0)), 10);
        let open = direction(&Estimate::one(&sample(30, 1.0, 4.0)), 10);
        let fail = direction(&Estimate::one(&sample(30, -1.0, 1.0)), 10);
        let few = direction(&Estimate::one(&[1.0, 2.0]), 10);
        assert_eq!(all_of(&[pass, pass]).0, Outcome::Reproduced);
        assert_eq!(all_of(&[pass, open]).0, Outcome::Inconclusive);
        assert_eq!(all_of(&[pass, open, fail]).0, Outcome::NotReproduced);
        assert_eq!(all_of(&[pass, few]).0, Outcome::TooFewSeeds(2));
        assert_eq!(all_of(&[pass, few]).1, None);
        assert_eq!(all_of(&[pass, open]).1, open.p);
        assert_eq!(all_of(&[]).0, Outcome::NoInterval);
        // Holm: 0.01, 0.04, 0.03 of three → 0.03, 0.06, 0.06; None stays out of the family
        let h = holm(&[Some(0.01), Some(0.04), None, Some(0.03)]);
        let h: Vec<_> = h
            .iter()
            .map(|p| p.map(|p| (p * 1e9).round() / 1e9))
            .collect();
        assert_eq!(h, vec![Some(0.03), Some(0.06), None, Some(0.06)]);
        assert_eq!(holm(&[Some(0.5), Some(0.9)]), vec![Some(1.0), Some(1.0)]);
    }
}
