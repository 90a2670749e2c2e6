//! Statistics over the seeds of a study (docs/method.md §15): the mean of a figure over the
//! seeds with its 95 % t-interval, `mean ± t_{0.975,n−1}·s/√n`, and the ratio of two designs'
//! figures with the interval of the per-seed log-ratios (a geometric-mean ratio).
//!
//! The quantile `t_{0.975,ν}` is a table for ν ≤ 30 (scipy.stats.t.ppf(0.975, ν), 16 digits) and
//! the Cornish–Fisher expansion of Abramowitz & Stegun 26.7.5 to the fourth order beyond (error
//! below 3e-8 for ν > 30); `fixtures/t_interval.json` (scripts/fixtures/gen_t_interval.py) checks
//! both against scipy. No statistics crate: statrs is not among the built dependencies here, and a
//! quantile at one level does not need one.

use serde::{Deserialize, Serialize};

/// `t_{0.975,ν}` for ν = 1 … 30 (scipy.stats.t.ppf).
const T975: [f64; 30] = [
    12.706204736174694,
    4.302652729749462,
    3.1824463052837078,
    2.7764451051977934,
    2.5705818356363146,
    2.4469118511449786,
    2.364624251592784,
    2.306004135204166,
    2.262157162798205,
    2.228138851986274,
    2.200985160091639,
    2.1788128296672284,
    2.1603686564627913,
    2.144786687917804,
    2.131449545559776,
    2.1199052992212546,
    2.1098155778333156,
    2.1009220402410382,
    2.0930240544083087,
    2.085963447265864,
    2.0796138447276795,
    2.0738730679040254,
    2.0686576104190486,
    2.0638985616280245,
    2.0595385527532972,
    2.0555294386428735,
    2.0518305164802846,
    2.0484071417952454,
    2.045229642132703,
    2.0422724563012378,
];

/// The standard normal quantile z_{0.975}.
const Z975: f64 = 1.959963984540054;

/// The Student t quantile `t_{0.975,ν}` (the 95 % two-sided interval); `NaN` for ν = 0.
pub fn t975(dof: usize) -> f64 {
    match dof {
        0 => f64::NAN,
        1..=30 => T975[dof - 1],
        _ => {
            // Abramowitz & Stegun 26.7.5: t = z + g1/ν + g2/ν² + g3/ν³ + g4/ν⁴.
            let (x, v) = (Z975, dof as f64);
            let (x2, x3) = (x * x, x * x * x);
            let (x5, x7, x9) = (x3 * x2, x3 * x2 * x2, x3 * x3 * x3);
            let g1 = (x3 + x) / 4.0;
            let g2 = (5.0 * x5 + 16.0 * x3 + 3.0 * x) / 96.0;
            let g3 = (3.0 * x7 + 19.0 * x5 + 17.0 * x3 - 15.0 * x) / 384.0;
            let g4 = (79.0 * x9 + 776.0 * x7 + 1482.0 * x5 - 1920.0 * x3 - 945.0 * x) / 92160.0;
            x + g1 / v + g2 / (v * v) + g3 / (v * v * v) + g4 / (v * v * v * v)
        }
    }
}

/// A figure over the seeds: the per-seed values, their mean and the 95 % t-interval on the mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeedInterval {
    /// One value per seed, in seed order.
    pub values: Vec<f64>,
    /// The mean (for a ratio: the geometric mean, `exp` of the mean log-ratio).
    pub mean: f64,
    /// Lower end of the 95 % interval.
    pub low: f64,
    /// Upper end of the 95 % interval.
    pub high: f64,
}

/// Mean, sample standard deviation (n − 1) and 95 % half-width `t_{0.975,n−1}·s/√n` of `x`.
fn mean_half_width(x: &[f64]) -> (f64, f64) {
    let n = x.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return (mean, f64::NAN);
    }
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, t975(n - 1) * (var / n as f64).sqrt())
}

impl SeedInterval {
    /// The mean of `values` and its 95 % t-interval `mean ± t_{0.975,n−1}·s/√n` (the ends are
    /// `NaN` for fewer than two values).
    pub fn of(values: Vec<f64>) -> Self {
        let (mean, hw) = mean_half_width(&values);
        Self {
            mean,
            low: mean - hw,
            high: mean + hw,
            values,
        }
    }

    /// The per-seed ratios `numerator[i] / denominator[i]`, their geometric mean and the interval
    /// `exp(mean ± t_{0.975,n−1}·s/√n)` of the log-ratios (a ratio's interval that stays positive
    /// and is the same read either way up). A non-positive value gives `NaN`.
    pub fn ratio(numerator: &[f64], denominator: &[f64]) -> Self {
        let values: Vec<f64> = numerator
            .iter()
            .zip(denominator)
            .map(|(a, b)| a / b)
            .collect();
        let logs: Vec<f64> = values
            .iter()
            .map(|&r| if r > 0.0 { r.ln() } else { f64::NAN })
            .collect();
        let (m, hw) = mean_half_width(&logs);
        Self {
            mean: m.exp(),
            low: (m - hw).exp(),
            high: (m + hw).exp(),
            values,
        }
    }
}
