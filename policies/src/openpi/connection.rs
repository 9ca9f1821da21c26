//! One websocket to an openpi-style server: the server speaks first (a metadata frame), then
//! each binary request gets one binary response; a text frame is the server's traceback.
//! A keeper thread answers the server's pings while no request is in flight (openpi's server
//! drops a client that leaves a ping unanswered for 20 s, which a long reset or scene build
//! would otherwise do). Connecting retries with back-off, as openpi's client waits for a server
//! that is still loading its checkpoint.

use std::io::ErrorKind;

use libero_interface::PolicyError;
use std::net::TcpStream;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::protocol::WebSocketConfig;

use rmpv::Value;
use tungstenite::{Message, WebSocket};

use super::wire;

#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// How long one request may wait for its response (the first includes the server's JIT).
    pub request_timeout: Duration,
    /// How long to keep retrying an unreachable server before giving up.
    pub connect_timeout: Duration,
    /// Sent as `Authorization: Api-Key KEY` in the handshake, as openpi-client sends its
    /// `api_key`; read from the environment ([`API_KEY_ENV`]), so no key lands in `run.json`.
    pub api_key: Option<String>,
    /// The largest message or frame accepted from the server (`?max_reply_mb=`).
    pub max_reply_bytes: usize,
}

/// The environment variable an openpi API key is read from.
pub const API_KEY_ENV: &str = "OPENPI_API_KEY";

/// The largest message and frame accepted from a server by default (PROTOCOLS.md):
/// tungstenite's defaults (16 MiB a frame, 64 MiB a message) are under a remote world model's
/// reply at `select:`'s defaults (2 views × 20 candidates × 5 frames × 224² × 3 bytes ≈ 30 MB).
pub const MAX_REPLY_BYTES: usize = 1 << 30;

impl Default for Settings {
    fn default() -> Self {
        Settings {
            request_timeout: Duration::from_secs(120),
            connect_timeout: Duration::from_secs(300),
            api_key: std::env::var(API_KEY_ENV).ok().filter(|k| !k.is_empty()),
            max_reply_bytes: MAX_REPLY_BYTES,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConnectionError {
    #[error("{url}: cannot connect within {seconds:.0} s: {detail}")]
    Connect { url: String, seconds: f64, detail: String },
    /// The server answered and said no (a handshake refused, no metadata): not retried.
    #[error("{url}: {detail}")]
    Refused { url: String, detail: String },
    #[error("{url}: the server failed:\n{traceback}")]
    Server { url: String, traceback: String },
    #[error("{url}: no response within {seconds:.0} s")]
    Timeout { url: String, seconds: f64 },
    #[error("{url}: the connection was lost: {detail}")]
    Lost { url: String, detail: String },
    #[error("{url}: {detail}")]
    Protocol { url: String, detail: String },
}

impl From<ConnectionError> for PolicyError {
    fn from(e: ConnectionError) -> Self {
        match e {
            ConnectionError::Server { url, traceback } => PolicyError::Server { url, traceback },
            ConnectionError::Timeout { .. } => PolicyError::Timeout(e.to_string()),
            ConnectionError::Connect { .. } | ConnectionError::Refused { .. } | ConnectionError::Lost { .. } => {
                PolicyError::Connection(e.to_string())
            }
            ConnectionError::Protocol { .. } => PolicyError::BadReply(e.to_string()),
        }
    }
}

type Socket = WebSocket<TcpStream>;

struct Shared {
    socket: Option<Socket>,
    /// Set by the keeper when the connection died while idle.
    idle_error: Option<String>,
}

pub struct Connection {
    url: String,
    settings: Settings,
    shared: Arc<Mutex<Shared>>,
    metadata: Value,
}

/// How often the keeper looks at an idle socket.
const KEEPER_PERIOD: Duration = Duration::from_millis(200);

impl Connection {
    pub fn new(url: &str, settings: Settings) -> Result<Self, ConnectionError> {
        if !url.starts_with("ws://") {
            return Err(ConnectionError::Protocol {
                url: url.into(),
                detail: "only ws:// addresses are supported (for wss://, put a TLS-terminating proxy in front)".into(),
            });
        }
        let shared = Arc::new(Mutex::new(Shared { socket: None, idle_error: None }));
        let keeper = Arc::downgrade(&shared);
        std::thread::spawn(move || {
            while let Some(shared) = keeper.upgrade() {
                keep_alive(&mut shared.lock().unwrap_or_else(|e| e.into_inner()));
                drop(shared);
                std::thread::sleep(KEEPER_PERIOD);
            }
        });
        Ok(Connection { url: url.into(), settings, shared, metadata: Value::Map(vec![]) })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// The metadata frame of the current connection (openpi's `get_server_metadata`).
    pub fn metadata(&self) -> &Value {
        &self.metadata
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Connects if not connected (a connection lost while idle is replaced), retrying with
    /// back-off up to the connect timeout.
    pub fn ensure_connected(&mut self) -> Result<(), ConnectionError> {
        let mut shared = self.lock();
        shared.idle_error = None;
        if shared.socket.is_some() {
            return Ok(());
        }
        let start = Instant::now();
        let mut wait = Duration::from_millis(250);
        loop {
            match self.open() {
                Ok((socket, metadata)) => {
                    shared.socket = Some(socket);
                    drop(shared);
                    self.metadata = metadata;
                    return Ok(());
                }
                Err(Open::Refused(detail)) => {
                    return Err(ConnectionError::Refused { url: self.url.clone(), detail });
                }
                Err(Open::Unreachable(detail)) => {
                    let elapsed = start.elapsed();
                    if elapsed + wait > self.settings.connect_timeout {
                        return Err(ConnectionError::Connect {
                            url: self.url.clone(),
                            seconds: self.settings.connect_timeout.as_secs_f64(),
                            detail,
                        });
                    }
                    std::thread::sleep(wait);
                    wait = (wait * 2).min(Duration::from_secs(5));
                }
            }
        }
    }

    /// One try. Only a server not yet listening (refused, reset, unreachable: openpi's client
    /// retries `ConnectionRefusedError` alone) is worth another; an answer that says no is not.
    fn open(&self) -> Result<(Socket, Value), Open> {
        let address = self.url.trim_start_matches("ws://");
        let host = address.split('/').next().unwrap_or(address);
        let unreachable = |e: std::io::Error| Open::Unreachable(e.to_string());
        let stream = TcpStream::connect(host).map_err(unreachable)?;
        stream.set_nodelay(true).map_err(unreachable)?;
        stream.set_read_timeout(Some(self.settings.request_timeout)).map_err(unreachable)?;
        let mut request = self.url.as_str().into_client_request().map_err(|e| Open::Refused(e.to_string()))?;
        if let Some(key) = &self.settings.api_key {
            let value = format!("Api-Key {key}")
                .parse()
                .map_err(|_| Open::Refused(format!("{API_KEY_ENV} is not a valid header value")))?;
            request.headers_mut().insert("Authorization", value);
        }
        let config = WebSocketConfig::default()
            .max_message_size(Some(self.settings.max_reply_bytes))
            .max_frame_size(Some(self.settings.max_reply_bytes));
        let (mut socket, _) =
            tungstenite::client::client_with_config(request, stream, Some(config)).map_err(|e| match e {
                tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r)) => {
                    let words = r.body().as_deref().map(String::from_utf8_lossy).unwrap_or_default().trim().to_string();
                    let hint = if matches!(r.status().as_u16(), 401 | 403) {
                        format!("; set {API_KEY_ENV} to its API key")
                    } else {
                        String::new()
                    };
                    let said = if words.is_empty() { String::new() } else { format!(": {words}") };
                    Open::Refused(format!("the server refused the handshake ({}{said}){hint}", r.status()))
                }
                tungstenite::HandshakeError::Failure(tungstenite::Error::Io(e)) => Open::Unreachable(e.to_string()),
                e => Open::Refused(format!("websocket handshake failed: {e}")),
            })?;
        let metadata = loop {
            match socket.read() {
                Ok(Message::Binary(bytes)) => {
                    break wire::decode(&bytes).map_err(|e| Open::Refused(format!("metadata frame: {e}")))?;
                }
                Ok(Message::Text(t)) => {
                    return Err(Open::Refused(format!("the server sent text instead of metadata:\n{t}")));
                }
                Ok(_) => continue,
                Err(tungstenite::Error::Io(e)) => return Err(Open::Unreachable(format!("no metadata frame: {e}"))),
                Err(e) => return Err(Open::Refused(format!("no metadata frame: {e}"))),
            }
        };
        Ok((socket, metadata))
    }

    /// Sends one request and waits for its response. Any failure drops the connection, so the
    /// next request reconnects; a connection lost since the last request is an error here (an
    /// episode must not silently continue on a restarted server).
    pub fn request(&mut self, message: &Value) -> Result<Value, ConnectionError> {
        if let Some(detail) = self.lock().idle_error.take() {
            return Err(ConnectionError::Lost { url: self.url.clone(), detail });
        }
        self.ensure_connected()?;
        let bytes = wire::encode(message);
        let mut shared = self.lock();
        let result = exchange(shared.socket.as_mut().expect("connected above"), bytes, self.settings.request_timeout);
        if result.is_err() {
            shared.socket = None;
        }
        drop(shared);
        let url = self.url.clone();
        match result {
            Ok(bytes) => {
                wire::decode(&bytes).map_err(|e| ConnectionError::Protocol { url, detail: format!("response: {e}") })
            }
            Err(Failure::Server(traceback)) => Err(ConnectionError::Server { url, traceback }),
            Err(Failure::Timeout) => {
                Err(ConnectionError::Timeout { url, seconds: self.settings.request_timeout.as_secs_f64() })
            }
            Err(Failure::Lost(detail)) => Err(ConnectionError::Lost { url, detail }),
            Err(Failure::TooLarge(detail)) => Err(ConnectionError::Protocol {
                url,
                detail: format!(
                    "the reply is over the {} MiB this client accepts (max_reply_mb, PROTOCOLS.md): {detail}",
                    self.settings.max_reply_bytes >> 20
                ),
            }),
        }
    }
}

/// Why one connection attempt failed.
enum Open {
    /// Nobody answered yet: tried again until the connect timeout.
    Unreachable(String),
    /// The server answered and refused.
    Refused(String),
}

enum Failure {
    Server(String),
    Timeout,
    Lost(String),
    /// The reply is over the size limit: the server's bad reply, not a lost connection.
    TooLarge(String),
}

fn exchange(socket: &mut Socket, bytes: Vec<u8>, timeout: Duration) -> Result<Vec<u8>, Failure> {
    let lost = |e: tungstenite::Error| Failure::Lost(e.to_string());
    socket.get_mut().set_read_timeout(Some(timeout)).map_err(|e| Failure::Lost(e.to_string()))?;
    socket.send(Message::binary(bytes)).map_err(lost)?;
    let deadline = Instant::now() + timeout;
    loop {
        match socket.read() {
            Ok(Message::Binary(b)) => return Ok(b.to_vec()),
            Ok(Message::Text(t)) => return Err(Failure::Server(t.to_string())),
            Ok(Message::Close(frame)) => {
                return Err(Failure::Lost(frame.map_or_else(
                    || "closed by the server".into(),
                    |f| format!("closed by the server ({}: {})", f.code, f.reason),
                )));
            }
            Ok(_) => continue,
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                if Instant::now() >= deadline {
                    return Err(Failure::Timeout);
                }
            }
            Err(tungstenite::Error::Capacity(e)) => return Err(Failure::TooLarge(e.to_string())),
            Err(e) => return Err(lost(e)),
        }
    }
}

/// Reads whatever an idle socket holds (pings, which queue pongs) and flushes the pongs.
fn keep_alive(shared: &mut Shared) {
    let Some(socket) = shared.socket.as_mut() else { return };
    if socket.get_mut().set_read_timeout(Some(Duration::from_millis(1))).is_err() {
        return;
    }
    let outcome = loop {
        match socket.read() {
            Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_)) => continue,
            Ok(Message::Close(_)) => break Err("closed by the server".to_string()),
            Ok(other) => {
                break Err(format!(
                    "unexpected {} message while idle",
                    if other.is_text() { "text" } else { "binary" }
                ));
            }
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                break Ok(());
            }
            Err(e) => break Err(e.to_string()),
        }
    };
    let outcome = outcome.and_then(|_| match socket.flush() {
        Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => Ok(()),
        other => other.map_err(|e| e.to_string()),
    });
    if let Err(detail) = outcome {
        shared.socket = None;
        shared.idle_error = Some(detail);
    }
}
