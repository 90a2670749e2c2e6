//! Polynomials, proper rational functions and transfer matrices, with their minimal state-space
//! realisation.

use super::connect::{hstack, vstack};
use super::minreal::{minreal, reduce_order};
use super::ss::{Domain, LtiError, Mat, StateSpace};
use nalgebra::DMatrix;
use num_complex::Complex64;
use std::ops::{Add, Mul, Neg};

/// A real polynomial, coefficients highest power first (numpy's convention), without leading
/// zeros; the zero polynomial is `[0]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Poly {
    coeffs: Vec<f64>,
}

impl Poly {
    /// Polynomial from coefficients (highest power first); leading exact zeros are dropped,
    /// an empty slice is the zero polynomial, NaN/Inf is an error.
    pub fn new(coeffs: &[f64]) -> Result<Self, LtiError> {
        if coeffs.iter().any(|c| !c.is_finite()) {
            return Err(LtiError::NonFinite {
                what: "polynomial coefficients".into(),
            });
        }
        Ok(Self::from_finite(coeffs.to_vec()))
    }

    fn from_finite(mut coeffs: Vec<f64>) -> Self {
        let lead = coeffs.iter().position(|&c| c != 0.0);
        match lead {
            Some(i) => {
                coeffs.drain(..i);
            }
            None => coeffs = vec![0.0],
        }
        Self { coeffs }
    }

    /// The constant polynomial `c`.
    pub fn constant(c: f64) -> Result<Self, LtiError> {
        Self::new(&[c])
    }

    /// Coefficients, highest power first (never empty).
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// Degree (0 for constants, including the zero polynomial).
    pub fn degree(&self) -> usize {
        self.coeffs.len() - 1
    }

    /// True for the zero polynomial.
    pub fn is_zero(&self) -> bool {
        self.coeffs.len() == 1 && self.coeffs[0] == 0.0
    }

    /// Drop leading coefficients with `|c| ≤ tol·max|cᵢ|` (numerically vanishing top terms).
    pub fn trimmed(&self, tol: f64) -> Poly {
        let big = self.coeffs.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let lead = self.coeffs.iter().position(|c| c.abs() > tol * big);
        match lead {
            Some(i) => Poly::from_finite(self.coeffs[i..].to_vec()),
            None => Poly::from_finite(Vec::new()),
        }
    }

    /// Value at a complex point (Horner's scheme).
    pub fn eval(&self, s: Complex64) -> Complex64 {
        self.coeffs
            .iter()
            .fold(Complex64::new(0.0, 0.0), |acc, &c| acc * s + c)
    }
}

impl Add for &Poly {
    type Output = Poly;
    /// Sum of two polynomials.
    fn add(self, other: &Poly) -> Poly {
        let len = self.coeffs.len().max(other.coeffs.len());
        let mut out = vec![0.0; len];
        for src in [&self.coeffs, &other.coeffs] {
            let off = len - src.len();
            for (k, v) in src.iter().enumerate() {
                out[off + k] += v;
            }
        }
        Poly::from_finite(out)
    }
}

impl Mul for &Poly {
    type Output = Poly;
    /// Product of two polynomials (coefficient convolution).
    fn mul(self, other: &Poly) -> Poly {
        let mut out = vec![0.0; self.coeffs.len() + other.coeffs.len() - 1];
        for (i, a) in self.coeffs.iter().enumerate() {
            for (j, b) in other.coeffs.iter().enumerate() {
                out[i + j] += a * b;
            }
        }
        Poly::from_finite(out)
    }
}

impl Neg for &Poly {
    type Output = Poly;
    /// `−p`.
    fn neg(self) -> Poly {
        Poly::from_finite(self.coeffs.iter().map(|c| -c).collect())
    }
}

/// A proper rational function `num/den` (`deg num ≤ deg den`, `den ≠ 0`).
#[derive(Clone, Debug, PartialEq)]
pub struct Rational {
    num: Poly,
    den: Poly,
}

impl Rational {
    /// `num/den`; an error for a zero denominator or an improper function.
    pub fn new(num: Poly, den: Poly) -> Result<Self, LtiError> {
        if den.is_zero() {
            return Err(LtiError::Invalid {
                what: "transfer function".into(),
                reason: "the denominator is the zero polynomial".into(),
            });
        }
        if !num.is_zero() && num.degree() > den.degree() {
            return Err(LtiError::Invalid {
                what: "transfer function".into(),
                reason: format!(
                    "improper: numerator degree {} exceeds denominator degree {}",
                    num.degree(),
                    den.degree()
                ),
            });
        }
        Ok(Self { num, den })
    }

    /// From coefficient slices (highest power first).
    pub fn from_coeffs(num: &[f64], den: &[f64]) -> Result<Self, LtiError> {
        Self::new(Poly::new(num)?, Poly::new(den)?)
    }

    /// Numerator.
    pub fn num(&self) -> &Poly {
        &self.num
    }

    /// Denominator.
    pub fn den(&self) -> &Poly {
        &self.den
    }

    /// Value `num(s)/den(s)` (infinite or NaN at a pole).
    pub fn eval(&self, s: Complex64) -> Complex64 {
        self.num.eval(s) / self.den.eval(s)
    }

    /// Controllable canonical form of this entry: with `den = a₀ sᵏ + … + a_k` made monic and
    /// `num = b₀ sᵏ + … + b_k`, `A` has first row `−a₁…−a_k` and ones on the sub-diagonal,
    /// `B = e₁`, `C_i = b_i − b₀ a_i`, `D = b₀` (all divided by `a₀`). When every `C_i` is at
    /// the roundoff level of its computation (`num = b₀·den`), the entry is the gain `b₀`.
    pub fn controllable_canonical(&self, domain: Domain) -> Result<StateSpace, LtiError> {
        let lead = self.den.coeffs[0];
        let k = self.den.degree();
        let den: Vec<f64> = self.den.coeffs.iter().map(|c| c / lead).collect();
        let mut num = vec![0.0; k + 1];
        if !self.num.is_zero() {
            let off = k - self.num.degree();
            for (i, c) in self.num.coeffs.iter().enumerate() {
                num[off + i] = c / lead;
            }
        }
        let d0 = num[0];
        if self.num.is_zero() || k == 0 {
            return StateSpace::gain(Mat::from_element(1, 1, d0), domain);
        }
        let mut a = Mat::zeros(k, k);
        for j in 0..k {
            a[(0, j)] = -den[j + 1];
        }
        for i in 1..k {
            a[(i, i - 1)] = 1.0;
        }
        let c = Mat::from_fn(1, k, |_, j| num[j + 1] - d0 * den[j + 1]);
        // num = d0·den up to roundoff (a biproper entry whose poles all cancel): a pure gain.
        let roundoff = (0..k).all(|j| {
            c[(0, j)].abs() <= 100.0 * f64::EPSILON * (num[j + 1].abs() + (d0 * den[j + 1]).abs())
        });
        if roundoff {
            return StateSpace::gain(Mat::from_element(1, 1, d0), domain);
        }
        let mut b = Mat::zeros(k, 1);
        b[(0, 0)] = 1.0;
        let ss = StateSpace::new(a, b, c, Mat::from_element(1, 1, d0), domain)?;
        Ok(ss)
    }
}

/// A matrix of proper rational functions (rows = outputs, columns = inputs) in a time domain.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferMatrix {
    entries: Vec<Vec<Rational>>,
    domain: Domain,
}

impl TransferMatrix {
    /// Checked constructor: at least one entry, all rows of the same length, a valid sample time.
    pub fn new(entries: Vec<Vec<Rational>>, domain: Domain) -> Result<Self, LtiError> {
        let cols = entries.first().map_or(0, |r| r.len());
        if entries.is_empty() || cols == 0 {
            return Err(LtiError::Invalid {
                what: "transfer matrix".into(),
                reason: "must have at least one row and one column".into(),
            });
        }
        if let Some((i, r)) = entries.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(LtiError::Invalid {
                what: "transfer matrix".into(),
                reason: format!(
                    "rows must have the same length: row 0 has {cols} entries, row {i} has {}",
                    r.len()
                ),
            });
        }
        if let Domain::Discrete { ts } = domain {
            if !(ts.is_finite() && ts > 0.0) {
                return Err(LtiError::SampleTime(ts));
            }
        }
        Ok(Self { entries, domain })
    }

    /// From nested coefficient lists `num[i][j]`, `den[i][j]` (highest power first).
    pub fn from_coeffs(
        num: &[Vec<Vec<f64>>],
        den: &[Vec<Vec<f64>>],
        domain: Domain,
    ) -> Result<Self, LtiError> {
        if num.len() != den.len() {
            return Err(LtiError::Invalid {
                what: "transfer matrix".into(),
                reason: format!(
                    "numerators have {} rows, denominators {}",
                    num.len(),
                    den.len()
                ),
            });
        }
        let mut entries = Vec::with_capacity(num.len());
        for (i, (nr, dr)) in num.iter().zip(den).enumerate() {
            if nr.len() != dr.len() {
                return Err(LtiError::Invalid {
                    what: "transfer matrix".into(),
                    reason: format!(
                        "row {i}: {} numerators but {} denominators",
                        nr.len(),
                        dr.len()
                    ),
                });
            }
            let row = nr
                .iter()
                .zip(dr)
                .map(|(n, d)| Rational::from_coeffs(n, d))
                .collect::<Result<Vec<_>, _>>()?;
            entries.push(row);
        }
        Self::new(entries, domain)
    }

    /// Number of outputs (rows).
    pub fn noutputs(&self) -> usize {
        self.entries.len()
    }

    /// Number of inputs (columns).
    pub fn ninputs(&self) -> usize {
        self.entries[0].len()
    }

    /// The entries, row by row.
    pub fn entries(&self) -> &[Vec<Rational>] {
        &self.entries
    }

    /// Time domain.
    pub fn domain(&self) -> Domain {
        self.domain
    }

    /// Value `G(s)` at a complex point (entries infinite or NaN at their poles).
    pub fn eval(&self, s: Complex64) -> DMatrix<Complex64> {
        DMatrix::from_fn(self.noutputs(), self.ninputs(), |i, j| {
            self.entries[i][j].eval(s)
        })
    }

    /// Minimal state-space realisation: each entry in controllable canonical form (its own
    /// pole-zero cancellations removed by the unbalanced staircase), the entries of a row joined by
    /// `hstack`, the rows by `vstack`, then [`minreal`] with its default tolerance, so that the
    /// order is the McMillan degree.
    pub fn realize(&self) -> Result<StateSpace, LtiError> {
        let mut rows: Option<StateSpace> = None;
        for row in &self.entries {
            let mut acc: Option<StateSpace> = None;
            for e in row {
                // An exact pole-zero cancellation inside an entry is an unobservable state of
                // its canonical form with a C entry at roundoff level; it is removed here,
                // before balancing (which would spread that roundoff over B and C).
                let g = reduce_order(&e.controllable_canonical(self.domain)?, 0.0, false)?;
                acc = Some(match acc {
                    None => g,
                    Some(prev) => hstack(&prev, &g)?,
                });
            }
            let r = acc.ok_or_else(|| LtiError::Invalid {
                what: "transfer matrix".into(),
                reason: "empty row".into(),
            })?;
            rows = Some(match rows {
                None => r,
                Some(prev) => vstack(&prev, &r)?,
            });
        }
        let full = rows.ok_or_else(|| LtiError::Invalid {
            what: "transfer matrix".into(),
            reason: "no rows".into(),
        })?;
        minreal(&full, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poly_arithmetic() {
        let p = Poly::new(&[0.0, 1.0, 2.0]).unwrap(); // s + 2
        assert_eq!(p.coeffs(), &[1.0, 2.0]);
        assert_eq!(p.degree(), 1);
        let q = Poly::new(&[1.0, -2.0]).unwrap();
        assert_eq!((&p * &q).coeffs(), &[1.0, 0.0, -4.0]);
        assert_eq!((&p + &(-&p)).coeffs(), &[0.0]);
        assert!((&p + &(-&p)).is_zero());
        assert_eq!((&p + &Poly::constant(1.0).unwrap()).coeffs(), &[1.0, 3.0]);
        let v = (&p * &q).eval(Complex64::new(0.0, 1.0));
        assert!((v - Complex64::new(-5.0, 0.0)).norm() < 1e-15);
        assert!(Poly::new(&[f64::NAN]).is_err());
        assert_eq!(
            Poly::new(&[1e-20, 1.0, 1.0])
                .unwrap()
                .trimmed(1e-12)
                .degree(),
            1
        );
    }

    #[test]
    fn rational_checks() {
        assert!(Rational::from_coeffs(&[1.0, 0.0, 0.0], &[1.0, 1.0]).is_err());
        assert!(Rational::from_coeffs(&[1.0], &[0.0]).is_err());
        assert!(Rational::from_coeffs(&[1.0], &[]).is_err());
        assert!(Rational::from_coeffs(&[0.0, 0.0, 0.0], &[1.0]).is_ok());
        assert!(TransferMatrix::new(vec![], Domain::Continuous).is_err());
        let r = Rational::from_coeffs(&[1.0], &[1.0, 1.0]).unwrap();
        assert!(TransferMatrix::new(
            vec![vec![r.clone()], vec![r.clone(), r]],
            Domain::Continuous
        )
        .is_err());
    }

    #[test]
    fn canonical_form_matches_rational() {
        let r = Rational::from_coeffs(&[2.0, 3.0, 1.0], &[2.0, 8.0, 10.0]).unwrap();
        let g = r.controllable_canonical(Domain::Continuous).unwrap();
        let s = Complex64::new(0.3, 1.7);
        // evaluate C (sI - A)^-1 B + D by hand for the 2-state companion form
        let a = g.a.map(|v| Complex64::new(v, 0.0));
        let si = DMatrix::<Complex64>::identity(2, 2) * s - a;
        let x = si.lu().solve(&g.b.map(|v| Complex64::new(v, 0.0))).unwrap();
        let val = (g.c.map(|v| Complex64::new(v, 0.0)) * x)[(0, 0)] + g.d[(0, 0)];
        assert!((val - r.eval(s)).norm() < 1e-14);
    }
}
