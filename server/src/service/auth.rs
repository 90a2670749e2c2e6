//! Authentication: the bearer tokens of the tenants (a session belongs to the token that opened
//! it) and the interceptor that checks them.

use std::sync::Arc;

use tonic::{Request, Status};

/// The bearer token of a request, if any.
fn token_of<T>(req: &Request<T>) -> Option<String> {
    req.metadata()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(|t| t.to_string())
}

/// The tenant of a request: its bearer token when `tokens` (the server's comma-separated tokens)
/// names at least one, else none (no authentication: every session is everyone's).
pub(super) fn tenant<T>(tokens: Option<&str>, req: &Request<T>) -> Option<String> {
    let authenticated = tokens.is_some_and(|t| t.split(',').any(|t| !t.trim().is_empty()));
    if authenticated {
        token_of(req)
    } else {
        None
    }
}

/// Bearer-token check for every RPC but health. The SHA-256 digests of the given and of every
/// accepted token are compared in constant time (the digests have one length, so neither the
/// length of a token nor which one matched shows in the timing).
#[derive(Clone)]
pub struct Auth {
    /// Digests of the accepted tokens; `None`: no authentication.
    digests: Option<Arc<[[u8; 32]]>>,
}

impl Auth {
    /// Accept the comma-separated tokens of `token` (empty entries ignored); `None` or no token:
    /// every call passes.
    pub fn new(token: Option<&str>) -> Self {
        let digests: Vec<[u8; 32]> = token
            .map(|t| {
                t.split(',')
                    .map(str::trim)
                    .filter(|t| !t.is_empty())
                    .map(|t| Self::digest(t.as_bytes()))
                    .collect()
            })
            .unwrap_or_default();
        Self {
            digests: (!digests.is_empty()).then(|| Arc::from(digests)),
        }
    }

    fn digest(b: &[u8]) -> [u8; 32] {
        <sha2::Sha256 as sha2::Digest>::digest(b).into()
    }

    /// True when `given` is one of the accepted tokens (always true without authentication).
    pub fn accepts(&self, given: Option<&str>) -> bool {
        use subtle::ConstantTimeEq;
        let Some(digests) = &self.digests else {
            return true;
        };
        let Some(given) = given else { return false };
        let d = Self::digest(given.as_bytes());
        let mut ok = subtle::Choice::from(0u8);
        for e in digests.iter() {
            ok |= d.ct_eq(e);
        }
        bool::from(ok)
    }
}

impl tonic::service::Interceptor for Auth {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        if self.digests.is_none() {
            return Ok(req);
        }
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        if self.accepts(given) {
            Ok(req)
        } else {
            Err(Status::unauthenticated("missing or wrong bearer token"))
        }
    }
}
