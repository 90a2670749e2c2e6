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

/// Why a bearer-token setting is refused (the server must not start with authentication off when
/// a token was asked for).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TokenError {
    /// Every comma-separated entry is empty or blank.
    #[error(
        "set but yields no usable token: every comma-separated entry is empty or blank \
         (unset it to serve without authentication)"
    )]
    NoToken,
    /// An entry has a character a client cannot send in the `authorization` header.
    #[error(
        "entry {entry} (counting from 1) has a character that cannot be sent in a gRPC metadata \
         value (printable ASCII only)"
    )]
    Unsendable {
        /// Which entry, from 1.
        entry: usize,
    },
}

/// The usable tokens of a comma-separated setting (entries trimmed, blank ones skipped).
fn parse_tokens(setting: &str) -> Result<Vec<&str>, TokenError> {
    let mut tokens = Vec::new();
    for (i, t) in setting.split(',').enumerate() {
        let t = t.trim();
        if t.is_empty() {
            continue;
        }
        if !t.bytes().all(|b| b == b'\t' || (b' '..=b'~').contains(&b)) {
            return Err(TokenError::Unsendable { entry: i + 1 });
        }
        tokens.push(t);
    }
    if tokens.is_empty() {
        return Err(TokenError::NoToken);
    }
    Ok(tokens)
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
    /// Accept the comma-separated tokens of `token` (entries trimmed, blank ones ignored); `None`:
    /// no authentication, every call passes. A setting that yields no usable token is refused
    /// (it never turns authentication off).
    pub fn new(token: Option<&str>) -> Result<Self, TokenError> {
        let Some(setting) = token else {
            return Ok(Self::disabled());
        };
        let digests: Vec<[u8; 32]> = parse_tokens(setting)?
            .into_iter()
            .map(|t| Self::digest(t.as_bytes()))
            .collect();
        Ok(Self {
            digests: Some(Arc::from(digests)),
        })
    }

    /// No authentication: every call passes.
    pub fn disabled() -> Self {
        Self { digests: None }
    }

    /// True when calls must carry an accepted token.
    pub fn is_enabled(&self) -> bool {
        self.digests.is_some()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_without_a_usable_token_is_refused_not_turned_off() {
        for setting in ["", " ", ",", " , ", ",,\t,", " ,  , "] {
            assert_eq!(
                Auth::new(Some(setting)).err(),
                Some(TokenError::NoToken),
                "{setting:?}"
            );
        }
        assert_eq!(
            Auth::new(Some("good, t\u{f6}ken")).err(),
            Some(TokenError::Unsendable { entry: 2 })
        );
        assert_eq!(
            Auth::new(Some("a,\u{7f}")).err(),
            Some(TokenError::Unsendable { entry: 2 })
        );
        let msg = TokenError::NoToken.to_string();
        assert!(msg.contains("no usable token"), "{msg}");
    }

    #[test]
    fn tokens_are_trimmed_and_blank_entries_skipped() {
        let auth = Auth::new(Some(" alpha , ,beta ")).expect("two tokens");
        assert!(auth.is_enabled());
        assert!(auth.accepts(Some("alpha")));
        assert!(auth.accepts(Some("beta")));
        assert!(!auth.accepts(Some(" alpha ")));
        assert!(!auth.accepts(Some("")));
        assert!(!auth.accepts(None));
        let off = Auth::new(None).expect("no setting");
        assert!(!off.is_enabled());
        assert!(off.accepts(None));
    }
}
