//! Helpers shared by the CLI tests.
#![allow(dead_code)]
use std::io::Write;
use std::process::{Command, Stdio};

/// `examples/state.json` as JSON.
pub fn example() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/state.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Runs `sixdma <sub> --input -` on `input`; returns (exit code, stdout, stderr).
pub fn run(sub: &str, input: &str) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sixdma"))
        .args([sub, "--input", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}
