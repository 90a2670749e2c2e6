//! The computed comparison words of the text ("better", "12 % lower") and the number formats of
//! the sentences and tables.

use crate::plot;

/// Relative differences at or below this count as "about the same" (1 %).
pub const SAME_TOLERANCE: f64 = 0.01;

/// The outcome of comparing a figure where lower is better with a baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Lower than the baseline by more than [`SAME_TOLERANCE`].
    Better,
    /// Higher than the baseline by more than [`SAME_TOLERANCE`].
    Worse,
    /// Within [`SAME_TOLERANCE`] of the baseline.
    Same,
    /// One of the two is not a finite number.
    Incomparable,
}

impl Verdict {
    /// Compare `value` with `baseline` (lower is better; relative to the baseline).
    pub fn lower_is_better(value: f64, baseline: f64) -> Verdict {
        let scale = baseline.abs().max(value.abs());
        if !(value.is_finite() && baseline.is_finite()) {
            Verdict::Incomparable
        } else if scale == 0.0 || (value - baseline).abs() <= SAME_TOLERANCE * scale {
            Verdict::Same
        } else if value < baseline {
            Verdict::Better
        } else {
            Verdict::Worse
        }
    }

    /// `better`, `worse`, `about the same`, `not comparable`.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::Worse => "worse",
            Verdict::Same => "about the same",
            Verdict::Incomparable => "not comparable",
        }
    }
}

/// `12 % lower`, `3.1× higher`, `equal`: the change of `value` relative to `baseline`.
pub fn relative_change(value: f64, baseline: f64) -> String {
    if baseline == 0.0 || !value.is_finite() || !baseline.is_finite() {
        return if value == baseline {
            "equal".into()
        } else {
            "not comparable".into()
        };
    }
    let ratio = value / baseline;
    if ratio >= 2.0 {
        format!("{ratio:.2}× higher")
    } else if ratio > 1.0 {
        format!("{:.1} % higher", (ratio - 1.0) * 100.0)
    } else if ratio == 1.0 {
        "equal".into()
    } else {
        format!("{:.1} % lower", (1.0 - ratio) * 100.0)
    }
}

pub(super) fn mm(v: f64) -> String {
    format!("{:.2} mm", v * 1e3)
}

pub(super) fn pct(v: f64) -> String {
    format!("{:.1} %", v * 100.0)
}

pub(super) fn us(v: f64) -> String {
    plot::time_label(v)
}

/// A factor for the text: `1.07`, `4.3`, `143`.
pub(super) fn factor(v: f64) -> String {
    if v < 2.0 {
        format!("{v:.2}")
    } else if v < 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

/// A number for a table cell: fixed for ordinary magnitudes, scientific otherwise.
pub(super) fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if !v.is_finite() {
        format!("{v}")
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}
