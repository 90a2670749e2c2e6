//! Shared fixture loading for the verification tests: the files under `fixtures/` are written by
//! `scripts/fixtures/*.py` from scipy, python-control and slycot.

#![allow(dead_code)]

use ltrmpc::lti::{Mat, StateSpace};
use num_complex::Complex64;
use serde::Deserialize;
use std::path::PathBuf;

/// A matrix as the fixture scripts write it: `{rows, cols, data}` row-major.
#[derive(Debug, Clone, Deserialize)]
pub struct FixMat {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl FixMat {
    pub fn mat(&self) -> Mat {
        assert_eq!(
            self.data.len(),
            self.rows * self.cols,
            "fixture matrix size"
        );
        Mat::from_row_slice(self.rows, self.cols, &self.data)
    }
}

/// A complex vector as `{re: [...], im: [...]}`.
#[derive(Debug, Clone, Deserialize)]
pub struct FixCVec {
    pub re: Vec<f64>,
    pub im: Vec<f64>,
}

impl FixCVec {
    pub fn values(&self) -> Vec<Complex64> {
        self.re
            .iter()
            .zip(&self.im)
            .map(|(&re, &im)| Complex64::new(re, im))
            .collect()
    }
}

/// One system of `fixtures/systems.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct FixSystem {
    pub name: String,
    pub category: String,
    pub a: FixMat,
    pub b: FixMat,
    pub c: FixMat,
    pub d: FixMat,
}

impl FixSystem {
    pub fn ss(&self) -> StateSpace {
        StateSpace::ss(self.a.mat(), self.b.mat(), self.c.mat(), self.d.mat())
            .expect("fixture system is well formed")
    }
}

/// Path of a file under the repository's `fixtures/`.
pub fn fixture_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("fixtures")
        .join(name)
}

/// Read and parse a fixture file.
pub fn load<T: for<'de> Deserialize<'de>>(name: &str) -> T {
    let path = fixture_path(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("cannot parse {}: {e}", path.display()))
}

/// The shared system set.
pub fn systems() -> Vec<FixSystem> {
    load("systems.json")
}

/// Relative difference ‖a − b‖_F / max(‖b‖_F, tiny).
pub fn rel_diff(a: &Mat, b: &Mat) -> f64 {
    assert_eq!(a.shape(), b.shape(), "shapes differ");
    let nb = b.norm();
    (a - b).norm() / nb.max(1e-300)
}
