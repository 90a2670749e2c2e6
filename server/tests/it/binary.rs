//! The `ltrmpc-server` binary prints its address, serves, and exits 0 on SIGTERM.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn prints_listening_address_and_exits_cleanly_on_sigterm() {
    let dir = std::env::temp_dir().join(format!("ltrmpc-bin-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ltrmpc-server"))
        .args(["--addr", "127.0.0.1:0", "--data-dir"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn server");
    let stdout = child.stdout.take().expect("piped stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("read first line");
    let addr = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
    let addr: std::net::SocketAddr = addr.parse().expect("HOST:PORT");
    assert_ne!(addr.port(), 0);
    std::net::TcpStream::connect(addr).expect("server accepts connections");
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("run kill");
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            assert!(status.success(), "exit status {status:?}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "server did not exit after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// `LTRMPC_TOKEN` set to a value with no usable token (blank entries only): the binary refuses to
/// start (exit code 2, a message naming the variable and why) instead of serving without
/// authentication.
#[test]
fn a_token_setting_without_a_usable_token_refuses_to_start() {
    use std::io::Read;
    let dir = tempfile::tempdir().expect("temp dir");
    for value in [" , ", "", ",", " \t "] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ltrmpc-server"))
            .args(["--addr", "127.0.0.1:0", "--data-dir"])
            .arg(dir.path())
            .env("LTRMPC_TOKEN", value)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn server");
        let pid = child.id();
        let (tx, rx) = std::sync::mpsc::channel();
        let mut stderr = child.stderr.take().expect("piped stderr");
        let mut stdout = child.stdout.take().expect("piped stdout");
        std::thread::spawn(move || {
            let mut err = String::new();
            let _ = stderr.read_to_string(&mut err);
            let _ = tx.send((child.wait(), err));
        });
        // A refusal is immediate; the bound only keeps a server that did start from hanging the
        // test (it would print its address and serve).
        let Ok((status, err)) = rx.recv_timeout(Duration::from_secs(30)) else {
            let mut out = String::new();
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            let _ = stdout.read_to_string(&mut out);
            panic!(
                "LTRMPC_TOKEN={value:?}: the server started ({out:?}): authentication would be off"
            );
        };
        let status = status.expect("wait");
        assert_eq!(status.code(), Some(2), "LTRMPC_TOKEN={value:?}: {err}");
        assert!(
            err.contains("LTRMPC_TOKEN") && err.contains("no usable token"),
            "LTRMPC_TOKEN={value:?}: {err}"
        );
    }
}
