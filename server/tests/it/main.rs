//! Tests of the ltrmpc-server binary as a process: its command line, and kill -9 under load with a restart on the same store.
//!
//! One test binary per package (one link instead of one per file): each module is one subject.

mod binary;
mod faults;
mod store_integrity;
