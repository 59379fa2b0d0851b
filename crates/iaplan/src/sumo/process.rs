//! Finding the `sumo` and `netgenerate` binaries and running `sumo` with a TraCI port.
//!
//! The binary is looked for, in order: the `--sumo PATH` given, the virtual environment that
//! `tools/sumo/setup.sh` creates (`tools/sumo/.venv`, from the current directory or the
//! repository this binary was built in), `PATH`, and `$SUMO_HOME/bin`. `netgenerate` is
//! looked for beside the `sumo` found.

use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::traci::{Connection, TraciError};

/// How to install SUMO, for error messages.
pub const INSTALL_HINT: &str =
    "install it with `bash tools/sumo/setup.sh` (Eclipse SUMO 1.28 from PyPI into tools/sumo/.venv), \
     or pass --sumo PATH, or put `sumo` on PATH, or set SUMO_HOME";

/// What went wrong with the SUMO process.
#[derive(Debug, thiserror::Error)]
pub enum SumoError {
    /// No binary found.
    #[error("`{name}` not found (looked in: {looked}); {hint}")]
    NotFound {
        /// Which binary.
        name: String,
        /// Where it was looked for.
        looked: String,
        /// How to install it.
        hint: &'static str,
    },
    /// The TraCI port is taken.
    #[error("TraCI port {port} is already in use on 127.0.0.1; pick another with --port, or 0 for a free one")]
    PortInUse {
        /// The port.
        port: u16,
    },
    /// SUMO could not be started.
    #[error("starting {path}: {source}")]
    Spawn {
        /// The binary.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// SUMO ended before or during the run.
    #[error("SUMO exited {when} ({status}); its last output:\n{log}")]
    Exited {
        /// When it was noticed.
        when: String,
        /// Its exit status.
        status: String,
        /// The end of its log.
        log: String,
    },
    /// A tool (netgenerate) failed.
    #[error("{tool} failed ({status}): {log}")]
    Tool {
        /// Which tool.
        tool: String,
        /// Its exit status.
        status: String,
        /// Its output.
        log: String,
    },
    /// The TraCI exchange failed while SUMO was still running.
    #[error(transparent)]
    Traci(#[from] TraciError),
    /// A file could not be written or read.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

fn venv_candidates() -> Vec<PathBuf> {
    let rel = Path::new("tools/sumo/.venv/lib");
    let mut roots = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        roots.push(cwd);
    }
    // The repository this binary was built from (crates/iaplan -> ../..).
    roots.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    let mut out = Vec::new();
    for r in roots {
        let lib = r.join(rel);
        let Ok(entries) = std::fs::read_dir(&lib) else {
            continue;
        };
        for e in entries.flatten() {
            out.push(e.path().join("site-packages/sumo/bin"));
        }
    }
    out
}

fn executable(p: &Path) -> bool {
    p.is_file()
}

/// Finds binary `name` (`sumo`, `netgenerate`): beside `given` when a path is given, else
/// in the places the module documents.
pub fn find_binary(name: &str, given: Option<&Path>) -> Result<PathBuf, SumoError> {
    let mut looked = Vec::new();
    if let Some(g) = given {
        let cand = if name == "sumo" {
            g.to_path_buf()
        } else {
            g.with_file_name(name)
        };
        if executable(&cand) {
            return Ok(cand);
        }
        looked.push(cand.display().to_string());
        if name == "sumo" {
            return Err(SumoError::NotFound {
                name: name.into(),
                looked: looked.join(", "),
                hint: INSTALL_HINT,
            });
        }
    }
    for dir in venv_candidates() {
        let cand = dir.join(name);
        if executable(&cand) {
            return Ok(cand);
        }
        looked.push(cand.display().to_string());
    }
    if looked.iter().all(|l| !l.contains(".venv")) {
        looked.push("tools/sumo/.venv".into());
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let cand = dir.join(name);
            if executable(&cand) {
                return Ok(cand);
            }
        }
        looked.push("PATH".into());
    }
    if let Some(home) = std::env::var_os("SUMO_HOME") {
        let cand = Path::new(&home).join("bin").join(name);
        if executable(&cand) {
            return Ok(cand);
        }
        looked.push(cand.display().to_string());
    } else {
        looked.push("$SUMO_HOME/bin (unset)".into());
    }
    Err(SumoError::NotFound {
        name: name.into(),
        looked: looked.join(", "),
        hint: INSTALL_HINT,
    })
}

/// A free TCP port on 127.0.0.1, or `port` itself after checking that it is free.
pub fn choose_port(port: u16) -> Result<u16, SumoError> {
    match TcpListener::bind(SocketAddr::from((Ipv4Addr::LOCALHOST, port))) {
        Ok(l) => Ok(l
            .local_addr()
            .map_err(|e| SumoError::Traci(e.into()))?
            .port()),
        Err(_) => Err(SumoError::PortInUse { port }),
    }
}

/// A running `sumo` and the TraCI connection to it. Dropping it closes the connection and
/// ends the process.
#[derive(Debug)]
pub struct Sumo {
    child: Child,
    log: PathBuf,
    /// The TraCI connection.
    pub conn: Connection,
    /// The port it listens on.
    pub port: u16,
    closed: bool,
    /// SUMO's version string (from `getVersion`).
    pub version: String,
}

/// The last `n` lines of a file (for error messages).
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.len().saturating_sub(n);
    let t = lines[start..].join("\n");
    if t.is_empty() {
        "(nothing)".into()
    } else {
        t
    }
}

impl Sumo {
    /// Starts `binary` with `args` and `--remote-port`, its output going to `log`, and
    /// connects (waiting up to `connect_timeout`); every later read waits at most
    /// `read_timeout`.
    pub fn start(
        binary: &Path,
        args: &[String],
        port: u16,
        log: &Path,
        connect_timeout: Duration,
        read_timeout: Duration,
    ) -> Result<Self, SumoError> {
        let port = choose_port(port)?;
        let file = |e| SumoError::File {
            path: log.display().to_string(),
            source: e,
        };
        let out = std::fs::File::create(log).map_err(file)?;
        let err = out.try_clone().map_err(file)?;
        let mut child = Command::new(binary)
            .args(args)
            .arg("--remote-port")
            .arg(port.to_string())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(|e| SumoError::Spawn {
                path: binary.display().to_string(),
                source: e,
            })?;
        let start = Instant::now();
        let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let stream = loop {
            if let Ok(Some(status)) = child.try_wait() {
                return Err(SumoError::Exited {
                    when: "before accepting the TraCI connection".into(),
                    status: status.to_string(),
                    log: tail(log, 15),
                });
            }
            match TcpStream::connect_timeout(&addr, Duration::from_millis(200)) {
                Ok(s) => break s,
                Err(_) if start.elapsed() < connect_timeout => {
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(SumoError::Exited {
                        when: format!(
                            "no TraCI connection on port {port} within {connect_timeout:?} ({e})"
                        ),
                        status: "killed".into(),
                        log: tail(log, 15),
                    });
                }
            }
        };
        let conn = Connection::new(stream, read_timeout).map_err(SumoError::Traci)?;
        let mut s = Self {
            child,
            log: log.to_path_buf(),
            conn,
            port,
            closed: false,
            version: String::new(),
        };
        // SUMO loads its input once a client is connected: the first exchange tells whether
        // it could.
        match s.conn.version() {
            Ok((_, v)) => s.version = v,
            Err(e) => return Err(s.explain(e, "while loading its input")),
        }
        Ok(s)
    }

    /// Turns a TraCI error into the clearer "SUMO exited" when the process has ended.
    pub fn explain(&mut self, e: TraciError, when: &str) -> SumoError {
        // Give a dying process a moment to be reaped.
        for _ in 0..20 {
            if let Ok(Some(status)) = self.child.try_wait() {
                self.closed = true;
                return SumoError::Exited {
                    when: when.into(),
                    status: status.to_string(),
                    log: tail(&self.log, 15),
                };
            }
            if !matches!(e, TraciError::Closed) {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        SumoError::Traci(e)
    }

    /// The process id (for tests that end SUMO from outside).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Closes the connection and waits for SUMO to end.
    pub fn close(mut self) -> Result<(), SumoError> {
        self.closed = true;
        let r = self.conn.close();
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            match self.child.try_wait() {
                Ok(Some(_)) => break,
                _ if Instant::now() > deadline => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    break;
                }
                _ => std::thread::sleep(Duration::from_millis(20)),
            }
        }
        r.map_err(SumoError::Traci)
    }
}

impl Drop for Sumo {
    fn drop(&mut self) {
        if !self.closed {
            let _ = self.conn.close();
        }
        if !matches!(self.child.try_wait(), Ok(Some(_))) {
            std::thread::sleep(Duration::from_millis(50));
            if !matches!(self.child.try_wait(), Ok(Some(_))) {
                let _ = self.child.kill();
            }
        }
        let _ = self.child.wait();
    }
}

/// Runs a tool (netgenerate) to completion; its output goes into the error when it fails.
pub fn run_tool(binary: &Path, args: &[String]) -> Result<(), SumoError> {
    let out = Command::new(binary)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| SumoError::Spawn {
            path: binary.display().to_string(),
            source: e,
        })?;
    if out.status.success() {
        Ok(())
    } else {
        let mut log = String::from_utf8_lossy(&out.stderr).into_owned();
        log.push_str(&String::from_utf8_lossy(&out.stdout));
        Err(SumoError::Tool {
            tool: binary.display().to_string(),
            status: out.status.to_string(),
            log,
        })
    }
}
