//! Bytes → `TuneRequest` → `Tune` (validation, then the tuning when the request is valid). With
//! an odd first byte the rest is merged onto the quadrotor request (protobuf merge: scalars
//! replaced, repeated fields appended), so that most inputs are near-valid and reach the numerics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ltrmpc_fuzz::{check, harness, quadrotor};
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use prost::Message;

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let req = if mode % 2 == 1 {
        let mut req = quadrotor();
        if req.merge(rest).is_err() {
            return;
        }
        req
    } else {
        let Ok(req) = pb::TuneRequest::decode(rest) else {
            return;
        };
        req
    };
    let h = harness();
    let r = h.rt.block_on(h.svc.tune(tonic::Request::new(req)));
    check("tune", &r);
});
