//! Bytes → `OpenSessionRequest` → `OpenSession` (then one step and a close when it opens). The
//! first byte decides whether the decoded controller id is replaced by the tuned one.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ltrmpc_fuzz::{check, harness};
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use prost::Message;
use tonic::Request;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let Ok(mut req) = pb::OpenSessionRequest::decode(rest) else {
        return;
    };
    let h = harness();
    if pick % 4 != 0 {
        req.controller_id = h.controller_id.clone();
    }
    h.rt.block_on(async {
        let r = h.svc.open_session(Request::new(req)).await;
        check("open_session", &r);
        if let Ok(resp) = r {
            let sid = resp.into_inner().session_id;
            let step = pb::StepRequest {
                session_id: sid.clone(),
                sequence: 1,
                y_measured: vec![0.0; 4],
                reference: vec![0.1, 0.2],
                solver: 0,
                applied_input: Vec::new(),
                bounds: None,
            };
            check("step", &h.svc.step(Request::new(step)).await);
            let close = pb::CloseSessionRequest { session_id: sid };
            let c = h.svc.close_session(Request::new(close)).await;
            assert!(c.is_ok(), "an opened session closes: {c:?}");
        }
    });
});
