//! Means and confidence intervals over seeds, and Student's t (from `statrs`) for the claims'
//! tests ([`crate::experiments::verdicts`]).

use statrs::distribution::{ContinuousCDF, StudentsT};

/// Student's t with `df` degrees of freedom (fractional for Welch's test); `None` when `df`
/// is not a positive number.
fn students_t(df: f64) -> Option<StudentsT> {
    (df.is_finite() && df > 0.0)
        .then(|| StudentsT::new(0.0, 1.0, df).ok())
        .flatten()
}

/// The `q` quantile of Student's t with `df` degrees of freedom (NaN when `df` ≤ 0).
pub fn t_quantile(q: f64, df: f64) -> f64 {
    students_t(df).map_or(f64::NAN, |t| t.inverse_cdf(q))
}

/// P(T ≥ `t`) for Student's t with `df` degrees of freedom (NaN when `df` ≤ 0).
pub fn t_upper_tail(t: f64, df: f64) -> f64 {
    students_t(df).map_or(f64::NAN, |d| d.sf(t))
}

/// The two-sided 95 % quantile of t for `df` degrees of freedom (NaN at 0).
pub fn t975(df: usize) -> f64 {
    t_quantile(0.975, df as f64)
}

/// Mean, sample standard deviation and the half-width of the 95 % interval of the mean.
///
/// At n = 1 the interval's half-width is reported as 0 (the reports print one seed's value
/// bare); a test of a claim never reads it: [`crate::experiments::verdicts`] asks for two seeds at least.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    pub ci95: f64,
}

pub fn summarize(xs: &[f64]) -> Summary {
    let n = xs.len();
    if n == 0 {
        return Summary {
            n,
            mean: f64::NAN,
            sd: f64::NAN,
            ci95: f64::NAN,
        };
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Summary {
            n,
            mean,
            sd: 0.0,
            ci95: 0.0,
        };
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let sd = var.sqrt();
    Summary {
        n,
        mean,
        sd,
        ci95: t975(n - 1) * sd / (n as f64).sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_interval() {
        let s = summarize(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.mean, 2.5);
        assert!((s.sd - 1.2909944).abs() < 1e-6);
        assert!((s.ci95 - 3.182446 * 1.2909944 / 2.0).abs() < 1e-5);
        assert_eq!(summarize(&[5.0]).ci95, 0.0);
        assert!(summarize(&[]).mean.is_nan());
    }

    #[test]
    fn t_against_the_printed_tables() {
        // two-sided 95 % and one-sided 95 % quantiles (any statistics table)
        for (df, q975, q95) in [
            (1.0, 12.706, 6.314),
            (2.0, 4.303, 2.920),
            (9.0, 2.262, 1.833),
            (29.0, 2.045, 1.699),
            (120.0, 1.980, 1.658),
        ] {
            assert!((t_quantile(0.975, df) - q975).abs() < 5e-4, "df {df}");
            assert!((t_quantile(0.95, df) - q95).abs() < 5e-4, "df {df}");
            assert!((t_upper_tail(q975, df) - 0.025).abs() < 1e-4, "df {df}");
        }
        assert!(t975(0).is_nan() && t_upper_tail(1.0, 0.0).is_nan());
        assert!((t_upper_tail(0.0, 7.5) - 0.5).abs() < 1e-12);
    }
}
