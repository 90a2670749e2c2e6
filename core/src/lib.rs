//! ltrmpc: frequency-domain tuning of output-feedback MPC after González Burgos, López Martínez,
//! van de Molengraft and Steinbuch (`docs/method.md`).
//!
//! The numerical method alone: linear systems (`lti`), Riccati equations (`riccati`), H∞ loop
//! shaping (`loopshape`), the tuning (`tuning`), the per-step laws (`mpc`), the observer
//! (`estimator`), sessions (`session`), and the studies (`reference`, `sim`, `study`). No transport lives here: the gRPC
//! service is the `ltrmpc-server` package, which adapts these types to protobuf.

#![warn(missing_docs)]

pub mod deadline;
pub mod error;
pub mod estimator;
pub mod loopshape;
pub mod lti;
pub mod mpc;
pub mod qp_sequence;
pub mod quadrotor;
pub mod reference;
pub mod riccati;
pub mod session;
pub mod sim;
pub mod study;
pub mod tuning;
