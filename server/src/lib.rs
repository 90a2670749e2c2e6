//! ltrmpc-server: the gRPC service of ltrmpc and its controller store.
//!
//! The method itself is the `ltrmpc` library; this crate only adapts it: `service` translates
//! protobuf to the library's domain types and back (in one place), `store` keeps the tuned
//! controllers' requests in redb under content-addressed ids.

pub mod service;
pub mod store;
