//! Stopping a render early: a flag that the render checks between tiles and light jobs,
//! set by Ctrl-C or SIGTERM (or by a caller of the library).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// A signal handler that could not be installed.
#[derive(Debug, thiserror::Error)]
#[error("cannot install the handler of signal {signal}: {source}")]
pub struct SignalError {
    /// The signal's number.
    pub signal: i32,
    /// What the system said.
    #[source]
    pub source: std::io::Error,
}

/// A request to stop, shared between the signal handlers and the render.
///
/// Clones share one flag. The default flag is never set unless [`StopFlag::request`]
/// is called or signal handlers are installed on it.
#[derive(Clone, Debug, Default)]
pub struct StopFlag {
    flag: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

impl StopFlag {
    /// A flag that is not set.
    pub fn new() -> StopFlag {
        StopFlag::default()
    }

    /// Whether a stop was requested.
    #[inline]
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Requests a stop.
    pub fn request(&self) {
        self.flag.store(true, Ordering::Relaxed);
    }

    /// The signal that requested the stop, if one did.
    pub fn signal(&self) -> Option<i32> {
        match self.signal.load(Ordering::Relaxed) {
            0 => None,
            s => i32::try_from(s).ok(),
        }
    }

    /// The exit status for a render stopped by this flag: 128 + the signal's number, as
    /// shells report a process ended by it (1 when no signal set the flag).
    pub fn exit_status(&self) -> u8 {
        self.signal().and_then(|s| u8::try_from(128 + s).ok()).unwrap_or(1)
    }

    /// Makes SIGINT (Ctrl-C) and SIGTERM set this flag. A second such signal ends the
    /// process at once, without writing anything: the user asked twice.
    pub fn install_signal_handlers(&self) -> Result<(), SignalError> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        use signal_hook::flag;
        for sig in [SIGINT, SIGTERM] {
            let status = 128 + sig;
            // The handlers run in the order registered: the conditional exit looks at the
            // flag before this signal sets it, so only a second signal exits.
            let fail = |source| SignalError { signal: sig, source };
            flag::register_conditional_shutdown(sig, status, Arc::clone(&self.flag)).map_err(fail)?;
            flag::register_usize(sig, Arc::clone(&self.signal), sig as usize).map_err(fail)?;
            flag::register(sig, Arc::clone(&self.flag)).map_err(fail)?;
        }
        Ok(())
    }
}
