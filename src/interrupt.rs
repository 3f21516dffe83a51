//! Stopping a long run from outside, as Ctrl-C does in Python: a flag that `process` and
//! `convert` look at between messages and scans. A run that sees it fails with
//! [`Error::Interrupted`], and leaves no output, as any failed run.
//!
//! The command line never sets it: there, Ctrl-C ends the process, and the outputs' temporary
//! files with it.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{Error, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Asks every run in this process to stop.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Clears a request, before new runs start.
pub fn reset() {
    REQUESTED.store(false, Ordering::Relaxed);
}

/// An error if a stop was asked for.
pub fn check() -> Result<()> {
    if REQUESTED.load(Ordering::Relaxed) {
        return Err(Error::Interrupted);
    }
    Ok(())
}
