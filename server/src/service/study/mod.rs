//! The `Study` RPC: conversion and validation of a `StudyRequest` (every error names the field path
//! from the request root, before any numerics), the concurrency limit, and the task that runs a
//! study on the blocking pool and streams its progress and report.
//!
//! Progress goes through a bounded channel with `try_send`: when the client reads slowly, updates
//! are dropped and the study never waits on it. When the client drops the stream (the receiver is
//! gone), or the server's study timeout passes, the progress callback returns `false` and the study
//! stops at its next progress point ([`StudyError::Cancelled`]); its thread then returns. The slot
//! is freed when the thread has returned and the report (or the status the study ended with) is
//! delivered, or the delivery deadline after the study's end has passed: a report nobody reads is
//! then dropped ([`delivery`]).
//!
//! `request` validates a request into a [`StudyJob`], `summary` runs it and assembles its report,
//! `run` runs it on the blocking pool with progress, cancellation and the deadline, `delivery`
//! hands its report to the client within the delivery deadline.

mod delivery;
mod request;
mod run;
mod summary;
#[cfg(test)]
mod tests;

use std::sync::Arc;

use ltrmpc::study::{LtrParams, PredictionParams, TrackingParams};
use ltrmpc::tuning::TunedController;

pub use delivery::{DeliveryHandle, DeliveryService, SLICE};
pub use request::study_request;
pub use run::{spawn, Slot, Studies, StudyUpdates};

/// A validated study, ready to run.
#[derive(Debug, Clone)]
pub enum StudyJob {
    /// The `tracking` study of a controller.
    Tracking {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: TrackingParams,
    },
    /// The `prediction` study on the controller's (stored) plant and spec.
    Prediction {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: PredictionParams,
    },
    /// The `ltr` study on the controller's (stored) plant and spec.
    Ltr {
        /// The controller.
        ctrl: Arc<TunedController>,
        /// The parameters.
        params: LtrParams,
    },
}

impl StudyJob {
    /// `tracking`, `prediction` or `ltr`.
    pub fn kind(&self) -> &'static str {
        match self {
            StudyJob::Tracking { .. } => "tracking",
            StudyJob::Prediction { .. } => "prediction",
            StudyJob::Ltr { .. } => "ltr",
        }
    }
}
