//! Bytes → `StepRequest` → `Step`. The first byte picks a pool session (or keeps the decoded id),
//! so that steps reach the laws and not only the id lookup.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ltrmpc_fuzz::{check, harness};
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let Ok(mut req) = pb::StepRequest::decode(rest) else {
        return;
    };
    let h = harness();
    if let Some(sid) = h.sessions.get(pick as usize % (h.sessions.len() + 1)) {
        req.session_id = sid.clone();
    }
    let r = h.rt.block_on(h.svc.step(tonic::Request::new(req)));
    check("step", &r);
});
