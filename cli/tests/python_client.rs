//! The Python client (`clients/python/`, standard library only) against a real `csm serve` and
//! `csm work` on loopback: its own unittest suite, run with this build's `csm` binary.

use std::process::Command;

#[test]
fn the_python_client_drives_a_real_server() {
    let tests = concat!(env!("CARGO_MANIFEST_DIR"), "/../clients/python/tests");
    let out = Command::new("python3")
        .args(["-m", "unittest", "discover", "-v", "-s", tests])
        .env("CSM_BIN", env!("CARGO_BIN_EXE_csm"))
        .output()
        .expect("python3 runs (the Python client's tests need Python 3.9 or later on PATH)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{}{stderr}", String::from_utf8_lossy(&out.stdout));
    assert!(out.status.success(), "the Python client's tests failed");
    assert!(
        stderr.contains("Ran 6 tests") && !stderr.contains("skipped"),
        "every test of the Python client ran"
    );
}
