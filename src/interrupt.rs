//! Ctrl-C: a run stops promptly and leaves no output behind.
//!
//! [`install`] (called once by the CLI) replaces the default SIGINT / SIGTERM action, which kills
//! the process wherever it is, by a handler that only sets a process-wide flag. Long loops poll
//! [`requested`]: the optimizer's iteration loop (through `Optimizer::set_interrupt`, so it stops
//! at its last accepted point), and every output set ([`crate::output::StagedFiles::commit`],
//! [`crate::output::write_atomic`]) refuses to put files in place once the flag is set, so a run
//! interrupted at any stage ends with [`Interrupted`] (exit code 130, as shells report a SIGINT)
//! and its staged temporary files removed. A second Ctrl-C exits at once with 130, for a stage
//! that does not poll the flag.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// The run was interrupted (Ctrl-C / SIGTERM): nothing was written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("interrupted (Ctrl-C): stopped without writing any output")]
pub struct Interrupted;

/// Installs the handler (once per process).
pub fn install() -> Result<(), ctrlc::Error> {
    ctrlc::set_handler(|| {
        if REQUESTED.swap(true, Ordering::SeqCst) {
            // The second request: the user insists.
            std::process::exit(130);
        }
    })
}

/// Whether an interrupt was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// `Err(Interrupted)` once an interrupt was requested.
pub fn check() -> Result<(), Interrupted> {
    if requested() {
        Err(Interrupted)
    } else {
        Ok(())
    }
}
