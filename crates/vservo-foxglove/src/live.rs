//! The live sink: Foxglove's WebSocket server (protocol `foxglove.websocket.v1`) on the
//! recorder's context, so it serves the channels the MCAP file gets.

use std::sync::Arc;
use std::time::Duration;

use foxglove::{Context, WebSocketServer, WebSocketServerHandle};

use crate::FoxgloveError;

/// The longest wait for the server's clients to be closed at the end.
const SHUTDOWN_WAIT: Duration = Duration::from_secs(2);

/// A running server.
pub(crate) struct Server {
    handle: WebSocketServerHandle,
}

impl Server {
    /// Starts serving `context` on `host:port` (the SDK's own tokio runtime, started once).
    pub(crate) fn start(context: &Arc<Context>, host: &str, port: u16) -> Result<Self, FoxgloveError> {
        let handle = WebSocketServer::new()
            .name("vservo")
            .context(context)
            .bind(host, port)
            .start_blocking()
            .map_err(|e| FoxgloveError::Server {
                address: format!("{host}:{port}"),
                message: e.to_string(),
            })?;
        Ok(Server { handle })
    }

    /// The port listened on.
    pub(crate) fn port(&self) -> u16 {
        self.handle.port()
    }

    /// Closes the clients' connections and stops listening, waiting at most
    /// [`SHUTDOWN_WAIT`] (the clients' tasks are aborted past it).
    pub(crate) fn stop(self) {
        let shutdown = self.handle.stop();
        let (done, waited) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            shutdown.wait_blocking();
            let _ = done.send(());
        });
        let _ = waited.recv_timeout(SHUTDOWN_WAIT);
    }
}
