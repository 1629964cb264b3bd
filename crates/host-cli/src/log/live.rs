//! The live view: a run served over Foxglove's WebSocket protocol (`foxglove.sdk.v1`)
//! while it is logged, through the Foxglove SDK's server (its `websocket` feature, no TLS).
//!
//! A [`LiveView`] is a second sink of the [`super::LogWriter`]: it advertises one channel per
//! [`Topic`] with the log's schema and message encoding, and every message the writer writes
//! to the MCAP file is handed to it as the same bytes at the same log time (board time, ns).
//! So the live view and the log cannot differ in what they carry, and Foxglove opens both with
//! the same layout.
//!
//! A viewer never slows the run: [`LiveView::publish`] only queues the message for each
//! subscribed client (the SDK's per-client queue of [`BACKLOG`] messages drops its oldest
//! when a client does not keep up), and the server runs on its own thread. At the end of the
//! run [`LiveView::close`] gives the clients [`CLOSE_GRACE`] to be sent the close and then
//! aborts what is left, so a client that stopped reading cannot hold the process.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use ::foxglove::{Context, PartialMetadata, RawChannel, WebSocketServerHandle};

use super::topics::Topic;

/// Messages queued per client before the oldest are dropped: about 0.2 s of a 1 kHz run
/// with every channel.
pub const BACKLOG: usize = 1024;

/// How long [`LiveView::close`] waits for the server's tasks to end before aborting them.
pub const CLOSE_GRACE: Duration = Duration::from_millis(500);

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address could not be bound (in use, not local, not permitted).
    #[error("--live {addr}: cannot listen: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The server's runtime or channels could not be set up.
    #[error("--live {addr}: cannot start the live view: {message}")]
    Start {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        message: String,
    },
}

/// A Foxglove WebSocket server with one channel per [`Topic`]. See the module docs.
pub struct LiveView {
    /// The SDK's context of the channels and the server (which holds it weakly): alive as long
    /// as the view.
    _context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    addr: SocketAddr,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

impl LiveView {
    /// Starts serving at `addr` (port 0 picks a free port; [`Self::addr`] says which) and
    /// advertises every topic's channel.
    pub fn serve(addr: SocketAddr) -> Result<Self, LiveError> {
        let start_err = |message: String| LiveError::Start { addr, message };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("zeroslack-live")
            .enable_all()
            .build()
            .map_err(|e| start_err(e.to_string()))?;
        let ctx = Context::new();
        let channels = Topic::ALL
            .iter()
            .map(|topic| {
                ctx.channel_builder(topic.name())
                    .message_encoding(topic.message_encoding())
                    .schema(topic.schema())
                    .build_raw()
                    .map_err(|e| start_err(e.to_string()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let server = ctx
            .websocket_server()
            .name(concat!("zeroslack ", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .message_backlog_size(BACKLOG)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| match e {
                ::foxglove::FoxgloveError::Bind(source) => LiveError::Bind { addr, source },
                other => start_err(other.to_string()),
            })?;
        let bound = SocketAddr::new(addr.ip(), server.port());
        Ok(Self {
            _context: ctx,
            channels,
            server: Some(server),
            runtime: Some(runtime),
            addr: bound,
        })
    }

    /// The address served (with the port chosen when 0 was asked for).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// What a viewer opens: `ws://ADDR`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Queues `message` (in `topic`'s encoding) at log time `log_time_ns` for every client
    /// subscribed to `topic`; returns at once whatever the clients do.
    pub fn publish(&self, topic: Topic, log_time_ns: u64, message: &[u8]) {
        if let Some(channel) = self.channels.get(topic.index()) {
            channel.log_with_meta(message, PartialMetadata::with_log_time(log_time_ns));
        }
    }

    /// Stops the server: clients get [`CLOSE_GRACE`] to be sent what is queued and the close,
    /// then every task left is aborted.
    pub fn close(mut self) {
        self.shut_down();
    }

    fn shut_down(&mut self) {
        let (Some(server), Some(runtime)) = (self.server.take(), self.runtime.take()) else {
            return;
        };
        let shutdown = server.stop();
        // A timeout drops the shutdown handle, which aborts the client tasks still running.
        // (The timer is made inside the runtime: tokio's timers need its context.)
        let _ =
            runtime.block_on(async { tokio::time::timeout(CLOSE_GRACE, shutdown.wait()).await });
        for channel in &self.channels {
            channel.close();
        }

        runtime.shutdown_timeout(CLOSE_GRACE);
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shut_down();
    }
}
