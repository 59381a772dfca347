//! Reliability of the real `csm` binary: a server started from an online backup, secrets kept
//! out of the logs, a solver panic reported at once. (The load, chaos and fuzz runs are
//! `csm-lab`'s, tested in `lab/tests/lab_runs.rs`.)

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

mod common;
use common::{Proc, small_job, until};
use csm_client::Client;
use csm_shared::service::JobStatus;

const CSM: &str = env!("CARGO_BIN_EXE_csm");

fn serve(
    db: &std::path::Path,
    listen: &str,
    lease_seconds: &str,
    envs: &[(&str, &str)],
) -> (Proc, String, mpsc::Receiver<String>) {
    let mut cmd = Command::new(CSM);
    cmd.args([
        "serve",
        "--listen",
        listen,
        "--lease-seconds",
        lease_seconds,
        "--db",
    ])
    .arg(db)
    .env("RUST_LOG", "warn")
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().expect("csm serve starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let (lines_tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(url) = line.split("listening on ").nth(1) {
                let _ = tx.send(url.trim().to_string());
            }
            let _ = lines_tx.send(line);
        }
    });
    let url = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the server says where it listens");
    (Proc(child), url, lines)
}

#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs the worker's fault hooks: --features fault-hooks"
)]
fn serve_resumes_a_job_from_an_online_backup() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("live.sqlite");
    let (server, url, _) = serve(&db, "127.0.0.1:0", "2", &[]);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(12, 21, 2)).unwrap().id;
    let worker = Proc(
        Command::new(CSM)
            .args(["work", "--server", &url, "--threads", "1"])
            .env("CSM_WORKER_DEBUG_DELAY_MS", "150")
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    until("some progress", Duration::from_secs(60), || {
        client.job(id).ok().filter(|j| j.progress.done >= 4)
    });
    // Online: the server and its worker keep running while the copy is taken.
    let backup = dir.path().join("backup.sqlite");
    let out = Command::new(CSM)
        .args(["db", "backup", "--db"])
        .arg(&db)
        .arg(&backup)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let at_backup = client.job(id).unwrap().progress.done;
    drop(worker);
    drop(server);
    // A new server on the copy has the job and finishes it.
    let (_server, url, _) = serve(&backup, "127.0.0.1:0", "2", &[]);
    let client = Client::new(&url, None);
    let resumed = client.job(id).unwrap();
    assert!(
        resumed.progress.done >= 4 && resumed.progress.done <= at_backup,
        "{} at backup time, {} in the copy",
        at_backup,
        resumed.progress.done
    );
    let _worker = Proc(
        Command::new(CSM)
            .args(["work", "--server", &url, "--threads", "1"])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let job = until("the job to finish", Duration::from_secs(60), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(job.status, JobStatus::Succeeded, "{:?}", job.error);
    assert_eq!(
        (job.progress.done, job.result.levels[0].dt.unwrap().count),
        (12, 12)
    );
}

#[test]
fn tokens_never_reach_the_logs() {
    let dir = tempfile::tempdir().unwrap();
    let (client_token, worker_token) = ("client-0123456789abcdef", "worker-fedcba9876543210");
    let (server, url, lines) = serve(
        &dir.path().join("jobs.sqlite"),
        "127.0.0.1:0",
        "2",
        &[
            ("RUST_LOG", "trace"),
            ("CSM_CLIENT_TOKEN", client_token),
            ("CSM_WORKER_TOKEN", worker_token),
        ],
    );
    let client = Client::new(&url, Some(client_token.to_string()));
    let id = client.submit(&small_job(2, 21, 2)).unwrap().id;
    let mut worker = Command::new(CSM)
        .args(["work", "--server", &url, "--threads", "1"])
        .env("RUST_LOG", "trace")
        .env("CSM_WORKER_TOKEN", worker_token)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let job = until("the job to finish", Duration::from_secs(60), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(job.status, JobStatus::Succeeded);
    let _ = worker.kill();
    let mut worker_log = String::new();
    worker
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut worker_log)
        .unwrap();
    let _ = worker.wait();
    drop(server);
    std::thread::sleep(Duration::from_millis(200));
    let server_log: Vec<String> = lines.try_iter().collect();
    let server_log = server_log.join("\n");
    assert!(
        server_log.contains("batch leased") && worker_log.contains("result posted"),
        "the logs are not at trace level:\n{server_log}\n{worker_log}"
    );
    for (name, log) in [("server", &server_log), ("worker", &worker_log)] {
        for secret in [client_token, worker_token] {
            assert!(!log.contains(secret), "the {name} log contains a token");
        }
        assert!(
            !log.to_ascii_lowercase().contains("bearer "),
            "the {name} log shows an authorization header"
        );
    }
}

/// A panic in the solver is caught by the worker and reported at once as the batch's failure:
/// with a ten-minute lease, the job fails after three attempts within a minute, its error
/// naming the panic, and the worker keeps running.
#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs the worker's fault hooks: --features fault-hooks"
)]
fn a_solver_panic_fails_the_batch_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("panic.sqlite");
    let (_server, url, _) = serve(&db, "127.0.0.1:0", "600", &[]);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(2, 21, 2)).unwrap().id;
    let mut worker = Proc(
        Command::new(CSM)
            .args(["work", "--server", &url, "--threads", "1"])
            .env("CSM_WORKER_DEBUG_PANIC", "21:0")
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let job = until("the job to fail", Duration::from_secs(60), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(job.status, JobStatus::Failed);
    let error = job.error.unwrap_or_default();
    assert!(error.contains("panicked"), "{error}");
    assert!(
        worker.0.try_wait().unwrap().is_none(),
        "the worker kept running"
    );
}
