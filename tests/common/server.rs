//! The project's test server (`tools/openpi_test_server.py`, on the `openpi-client` package
//! from PyPI) started for a test, in a Python environment the first test to need it creates in
//! the user cache.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;

use serde_json::Value;

/// openpi-client's own pins (its pyproject and openpi's uv.lock).
const PACKAGES: &[&str] = &["openpi-client==0.1.2", "websockets==15.0.1", "msgpack==1.1.0", "numpy==1.26.4"];

pub fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| super::venv("openpi-client-venv", PACKAGES).join("bin").join("python"))
}

pub struct Server {
    child: Child,
    pub url: String,
    pub log: PathBuf,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A port nothing listens on (yet).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

impl Server {
    pub fn start(dir: &Path, name: &str, args: &[&str]) -> Server {
        Server::start_on(dir, name, free_port(), args)
    }

    pub fn start_on(dir: &Path, name: &str, port: u16, args: &[&str]) -> Server {
        let log = dir.join(format!("{name}.jsonl"));
        let errors = dir.join(format!("{name}.stderr"));
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/openpi_test_server.py");
        let mut child = Command::new(python())
            .arg(script)
            .args(["--port", &port.to_string(), "--log"])
            .arg(&log)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&errors).unwrap())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(
            line.starts_with("serving"),
            "the test server did not start: {}",
            std::fs::read_to_string(&errors).unwrap_or_default()
        );
        Server { child, url: format!("ws://127.0.0.1:{port}"), log }
    }

    pub fn requests(&self) -> Vec<Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }
}
