//! Ctrl-C as a flag: the commands and scenarios that drive a device (`vservo ptz`, `follow`,
//! the `triangle-head` scenario) stop it and end cleanly instead of being killed.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by Ctrl-C (once [`watch_ctrl_c`] has run).
pub(crate) static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Makes Ctrl-C set [`INTERRUPTED`] instead of killing the process.
pub(crate) fn watch_ctrl_c() {
    // Installing twice fails; the first handler is the one we want either way.
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
}
