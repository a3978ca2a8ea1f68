//! The statistics of the Monte Carlo study: means with t intervals, proportions with Wilson intervals, and
//! the exact McNemar test for paired accident outcomes.

use serde::{Deserialize, Serialize};

/// A value with its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub value: f64,
    pub ci95_low: f64,
    pub ci95_high: f64,
}

/// Two-sided 97.5 % quantile of Student's t with `dof` degrees of freedom.
pub fn t_quantile_975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
        2.045, 2.042,
    ];
    match dof {
        0 => f64::NAN,
        1..=30 => TABLE[dof - 1],
        // Cornish-Fisher expansion around the normal quantile; below 1e-3 of the exact value past 30
        _ => {
            let z: f64 = 1.959_963_985;
            let n = dof as f64;
            z + (z.powi(3) + z) / (4.0 * n) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n)
        }
    }
}

/// Sample mean with a t interval (NaN when there are no samples; a zero-width interval for one).
pub fn mean_ci(samples: &[f64]) -> Estimate {
    let n = samples.len();
    if n == 0 {
        return Estimate {
            value: f64::NAN,
            ci95_low: f64::NAN,
            ci95_high: f64::NAN,
        };
    }
    let mean = samples.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Estimate {
            value: mean,
            ci95_low: mean,
            ci95_high: mean,
        };
    }
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile_975(n - 1) * (var / n as f64).sqrt();
    Estimate {
        value: mean,
        ci95_low: mean - half,
        ci95_high: mean + half,
    }
}

/// A proportion `k / n` with its Wilson score interval.
pub fn proportion_ci(k: usize, n: usize) -> Estimate {
    if n == 0 {
        return Estimate {
            value: f64::NAN,
            ci95_low: f64::NAN,
            ci95_high: f64::NAN,
        };
    }
    let z: f64 = 1.959_963_985;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    Estimate {
        value: p,
        ci95_low: (centre - half).max(0.0),
        ci95_high: (centre + half).min(1.0),
    }
}

/// Exact McNemar test: `b` pairs where only the first strategy had an accident, `c` where only the second
/// did. Two-sided p-value of the binomial test of `b` out of `b + c` against 1/2 (1 when `b + c = 0`).
pub fn mcnemar_exact(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // P(X <= k) for X ~ Bin(n, 1/2), summed in log space so large n does not overflow
    let ln_half_n = -(n as f64) * std::f64::consts::LN_2;
    let mut ln_choose = 0.0; // ln C(n, 0)
    let mut cdf = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_choose += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        cdf += (ln_choose + ln_half_n).exp();
    }
    (2.0 * cdf).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_interval_matches_a_hand_computation() {
        let e = mean_ci(&[1.0, 2.0, 3.0, 4.0]);
        // mean 2.5, s = 1.2910, t(3) = 3.182: half-width 2.054
        assert!((e.value - 2.5).abs() < 1e-12);
        assert!((e.ci95_high - 2.5 - 3.182 * 1.290_994_448_7 / 2.0).abs() < 1e-9);
        assert!(mean_ci(&[]).value.is_nan());
    }

    #[test]
    fn t_quantile_is_continuous_past_the_table() {
        assert!((t_quantile_975(30) - t_quantile_975(31)).abs() < 0.01);
        assert!((t_quantile_975(1000) - 1.962).abs() < 1e-3);
    }

    #[test]
    fn wilson_interval_known_values() {
        // 42 of 100: Wilson 95 % interval [0.3280, 0.5179]
        let e = proportion_ci(42, 100);
        assert!((e.ci95_low - 0.3280).abs() < 1e-4 && (e.ci95_high - 0.5179).abs() < 1e-4);
        let zero = proportion_ci(0, 20);
        assert_eq!(zero.ci95_low, 0.0);
        assert!(zero.ci95_high > 0.1 && zero.ci95_high < 0.2);
    }

    #[test]
    fn mcnemar_known_values() {
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // b = 1, c = 9: 2 * P(X <= 1 | n = 10) = 2 * 11 / 1024
        assert!((mcnemar_exact(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
        assert!((mcnemar_exact(5, 5) - 1.0).abs() < 1e-12);
        assert!(mcnemar_exact(0, 300) < 1e-80);
    }
}
