//! Bytes → `TuneRequest` → `Tune` (validation, then the tuning when the request is valid).
#![no_main]

use libfuzzer_sys::fuzz_target;
use ltrmpc_fuzz::{check, harness};
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    let Ok(req) = pb::TuneRequest::decode(data) else {
        return;
    };
    let h = harness();
    let r = h.rt.block_on(h.svc.tune(tonic::Request::new(req)));
    check("tune", &r);
});
