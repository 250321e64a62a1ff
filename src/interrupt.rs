//! SIGINT and SIGTERM as a request to stop: a run ends at the next control period with the
//! status `interrupted`, and its files are written as for any other end. A second signal of the
//! same kind ends the process at once (exit 1).
//!
//! `signal-hook` sets an atomic flag from the signal handler (async-signal safe, no thread) and
//! covers both signals with one call each; `ctrlc` needs a thread and a feature for SIGTERM.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

struct Flags {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
}

fn flags() -> &'static Flags {
    static F: OnceLock<Flags> = OnceLock::new();
    F.get_or_init(|| Flags {
        int: Arc::new(AtomicBool::new(false)),
        term: Arc::new(AtomicBool::new(false)),
    })
}

/// Installs the handlers (the CLI does; a library user may). Without them a signal keeps its
/// default action.
pub fn install() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    use signal_hook::flag;
    let f = flags();
    for (sig, fl) in [(SIGINT, &f.int), (SIGTERM, &f.term)] {
        // Order matters: the shutdown check sees the flag as it was before this signal.
        flag::register_conditional_shutdown(sig, 1, Arc::clone(fl))?;
        flag::register(sig, Arc::clone(fl))?;
    }
    Ok(())
}

/// The signal that asked to stop (`SIGINT` or `SIGTERM`), if one did.
pub fn requested() -> Option<&'static str> {
    let f = flags();
    if f.int.load(Ordering::Relaxed) {
        Some("SIGINT")
    } else if f.term.load(Ordering::Relaxed) {
        Some("SIGTERM")
    } else {
        None
    }
}

/// Asks to stop as SIGTERM would (for tests and embedding programs).
pub fn request() {
    flags().term.store(true, Ordering::Relaxed);
}

/// Clears a request (a program that goes on after an interrupted run).
pub fn clear() {
    let f = flags();
    f.int.store(false, Ordering::Relaxed);
    f.term.store(false, Ordering::Relaxed);
}
