//! Child processes for the CLI tests: killed and reaped however a test ends, waited for
//! with a deadline.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// A child process killed when dropped.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits at most `limit` for the child to exit.
pub fn wait(child: &mut Killed, limit: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.0.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < limit, "the process did not end within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}
