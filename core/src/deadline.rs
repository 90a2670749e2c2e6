//! A deadline for long computations. A tuning checks it between its stages and inside its
//! frequency loops, so work whose caller has given up (a request past its timeout) stops within
//! one stage instead of running to its end.

use std::time::{Duration, Instant};

/// When a computation should give up; [`Deadline::none`] never expires.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Deadline(Option<Instant>);

/// The deadline passed before the computation finished.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("stopped: the deadline passed before the computation finished")]
pub struct Expired;

impl Deadline {
    /// No deadline.
    pub fn none() -> Self {
        Self(None)
    }

    /// Expires at `at`.
    pub fn at(at: Instant) -> Self {
        Self(Some(at))
    }

    /// Expires `d` from now (never, if that is beyond what an `Instant` can hold).
    pub fn after(d: Duration) -> Self {
        Self(Instant::now().checked_add(d))
    }

    /// True once the deadline has passed.
    pub fn expired(&self) -> bool {
        self.0.is_some_and(|t| Instant::now() >= t)
    }

    /// `Err(Expired)` once the deadline has passed.
    pub fn check(&self) -> Result<(), Expired> {
        if self.expired() {
            Err(Expired)
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn none_never_expires_and_past_deadlines_do() {
        assert!(Deadline::none().check().is_ok());
        assert!(Deadline::after(Duration::from_secs(3600)).check().is_ok());
        assert_eq!(Deadline::at(Instant::now()).check(), Err(Expired));
        assert!(Deadline::after(Duration::MAX).check().is_ok());
    }
}
