//! Helpers shared by the CLI's process-level tests.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use csm_shared::service::{JobRequest, LevelSpec};

const CSM: &str = env!("CARGO_BIN_EXE_csm");

/// Polls `f` every 50 ms until it yields a value; fails the test after `timeout`.
#[allow(dead_code)] // not every test binary polls
pub fn until<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A child process killed (SIGKILL) when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `csm serve` on `listen` and returns it with its URL (read from its stderr).
#[allow(dead_code)] // not every test binary starts its own server this way
pub fn serve(db: &std::path::Path, listen: &str, lease_seconds: u32) -> (Proc, String) {
    serve_env(db, listen, lease_seconds, &[])
}

/// [`serve`] with environment variables set (the tokens, for example).
#[allow(dead_code)]
pub fn serve_env(
    db: &std::path::Path,
    listen: &str,
    lease_seconds: u32,
    env: &[(&str, &str)],
) -> (Proc, String) {
    let mut child = Command::new(CSM)
        .args(["serve", "--listen", listen, "--db"])
        .arg(db)
        .args(["--lease-seconds", &lease_seconds.to_string()])
        .envs(env.iter().copied())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("csm serve starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(url) = line.split("listening on ").nth(1) {
                let _ = tx.send(url.trim().to_string());
            }
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the server says where it listens");
    (Proc(child), url)
}

/// A job of `configs` configurations at N = 8, L = 2 (gamma 0.9, y 10, phi 0.2), `batch_size`
/// to a batch: seconds to solve.
#[allow(dead_code)]
pub fn small_job(configs: u32, seed: u64, batch_size: u32) -> JobRequest {
    JobRequest {
        hq_qmax: None,
        gamma: 0.9,
        y: 10.0,
        phi: 0.2,
        target: None,
        max_configs: None,
        max_cpu_seconds: None,
        targets: None,
        quantities: None,
        plan: Some(vec![LevelSpec {
            n: 8,
            order: 2,
            configs,
            two_body: false,
            reference_order: None,
        }]),
        seed: Some(seed),
        batch_size: Some(batch_size),
        compute: None,
    }
}

/// `csm work` with one solver thread; `delay_ms > 0` sleeps before each configuration, through
/// the worker's fault hooks (so only a test run with `--features fault-hooks` may ask for it).
#[allow(dead_code)]
pub fn work(url: &str, delay_ms: u64) -> Proc {
    let mut cmd = Command::new(CSM);
    cmd.args(["work", "--server", url, "--threads", "1"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if delay_ms > 0 {
        cmd.env("CSM_WORKER_DEBUG_DELAY_MS", delay_ms.to_string());
    }
    Proc(cmd.spawn().expect("csm work starts"))
}

/// Where a test's screenshot goes: `$CSM_ARTIFACT_DIR/NAME` (CI collects the folder),
/// default the target directory's `tmp/`; an old file of that name is removed first.
#[allow(dead_code)]
pub fn artifact(name: &str) -> std::path::PathBuf {
    let dir = std::env::var_os("CSM_ARTIFACT_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    path
}

/// Checks that `path` holds a PNG screenshot of some substance, and says where it is.
#[allow(dead_code)]
pub fn check_screenshot(path: &std::path::Path) {
    let png = std::fs::read(path).expect("the screenshot is written");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    eprintln!("screenshot: {}", path.display());
}
