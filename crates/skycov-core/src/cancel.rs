//! The cancellation hook of the long builds (seconds each: covariance tables, controller
//! tables, the loop-horizon table), so that a caller can stop them (Ctrl-C in Python).

use crate::error::{Error, Result};

/// Polled by the long builds between units of work (a frame rate, a noise node, a table
/// node, a grid row); `true` stops the build with [`interrupted`].
pub type Cancel<'a> = &'a (dyn Fn() -> bool + Sync);

/// The hook of callers that never stop a build.
pub fn never() -> bool {
    false
}

/// The error of a build stopped through its [`Cancel`] hook.
pub fn interrupted() -> Error {
    Error::invalid("preparation", "interrupted", "stopped by the caller (Ctrl-C)")
}

/// `Err(interrupted())` once the hook asks to stop.
#[inline]
pub fn poll(cancel: Cancel<'_>) -> Result<()> {
    if cancel() {
        Err(interrupted())
    } else {
        Ok(())
    }
}
