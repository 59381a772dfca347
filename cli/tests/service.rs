//! End to end: the real `csm serve` binary on a temporary SQLite file and real `csm work`
//! processes on loopback run small jobs (N = 8, L = 2) to completion; the merged result must
//! equal the same configurations solved directly. Faults: a worker killed with SIGKILL while it
//! holds a lease (the batch is leased again, the result is the same), and the server killed
//! and restarted mid-job on the same file (nothing is lost).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{serve, small_job, until, work};
use csm_client::Client;
use csm_compute::LevelJob;
use csm_shared::service::{BatchView, JobRequest, JobStatus, JobView, LevelSpec, Partial};

const CSM: &str = env!("CARGO_BIN_EXE_csm");

fn finished(client: &Client, id: i64) -> JobView {
    until("the job to finish", Duration::from_secs(120), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    })
}

fn batches(client: &Client, id: i64) -> Vec<BatchView> {
    let (_, text) = client
        .raw("GET", &format!("/v1/jobs/{id}/batches"), None)
        .unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The job's level statistics equal those of the same configurations solved here.
fn check_against_direct(job: &JobView) {
    assert_eq!(job.status, JobStatus::Succeeded, "{:?}", job.error);
    let s = &job.spec;
    for (level, result) in s.plan.iter().zip(&job.result.levels) {
        let lj = LevelJob::of_spec(s, *level);
        let direct: Vec<_> = (0..level.configs as u64)
            .map(|k| lj.solve_configuration(k, None).unwrap())
            .collect();
        let d = Partial::of(&direct);
        assert_eq!(result.configs, level.configs as u64);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
        for (name, got, want) in [
            ("dt", result.dt, d.dt),
            ("dr", result.dr, d.dr),
            ("k", result.k, d.k),
            ("eta", result.eta, d.eta.unwrap()),
        ] {
            let got = got.unwrap();
            assert_eq!(got.count, want.count, "{name}");
            assert!(
                rel(got.mean, want.mean) < 1e-12,
                "{name}: mean {} vs {}",
                got.mean,
                want.mean
            );
            assert!(
                rel(got.stderr.unwrap(), want.stderr().unwrap()) < 1e-9,
                "{name}: stderr {:?} vs {:?}",
                got.stderr,
                want.stderr()
            );
        }
    }
    let coefficients = job
        .result
        .coefficients
        .as_ref()
        .expect("coefficients of a finished job");
    // One plain level: Dr as averaged, Dt raised by the finite-size term, no claim on L.
    let from = &job.result.levels[job.result.extrapolation.as_ref().unwrap().from_level];
    assert_eq!(coefficients.dr.value, from.dr.unwrap().mean);
    assert!(coefficients.dt.value > from.dt.unwrap().mean);
    assert!(coefficients.dr.systematic.is_none());
    assert!(!job.result.provenance.worker_hosts.is_empty());
}

#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs the worker's fault hooks: --features fault-hooks"
)]
fn two_workers_finish_a_job_after_one_is_killed_mid_batch() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 2);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(6, 3, 2)).unwrap().id;
    // A worker that leases a batch and then sits on it (heartbeating) until killed.
    let mut stuck = work(&url, 600_000);
    let held = until("a batch leased", Duration::from_secs(30), || {
        batches(&client, id)
            .into_iter()
            .find(|b| b.status == "leased")
    });
    stuck.0.kill().unwrap();
    let _ = stuck.0.wait();
    let start = Instant::now();
    let a = work(&url, 0);
    let b = work(&url, 0);
    let job = finished(&client, id);
    eprintln!(
        "job finished {:.2} s after the kill",
        start.elapsed().as_secs_f64()
    );
    check_against_direct(&job);
    let again = batches(&client, id)
        .into_iter()
        .find(|x| x.id == held.id)
        .unwrap();
    assert_eq!(again.status, "done");
    assert!(again.attempts >= 2 && again.failures >= 1, "{again:?}");
    // Resubmitting the same job returns it.
    let dup = client.submit(&small_job(6, 3, 2)).unwrap();
    assert!(dup.deduplicated && dup.id == id);
    // SIGTERM stops the idle workers cleanly.
    for w in [a, b] {
        let pid = w.0.id().to_string();
        assert!(
            Command::new("kill")
                .args(["-TERM", &pid])
                .status()
                .unwrap()
                .success()
        );
        let mut w = w;
        let status = until("the worker to exit", Duration::from_secs(20), || {
            w.0.try_wait().unwrap()
        });
        assert!(status.success(), "{status:?}");
    }
}

#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs the worker's fault hooks: --features fault-hooks"
)]
fn a_server_restart_mid_job_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("jobs.sqlite");
    let (server, url) = serve(&db, "127.0.0.1:0", 5);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(10, 11, 2)).unwrap().id;
    let _worker = work(&url, 150);
    until("some progress", Duration::from_secs(60), || {
        client.job(id).ok().filter(|j| j.progress.done >= 2)
    });
    drop(server); // SIGKILL
    std::thread::sleep(Duration::from_millis(300));
    let listen = url.trim_start_matches("http://").to_string();
    let (_server, url2) = serve(&db, &listen, 5);
    assert_eq!(url2, url);
    let job = finished(&client, id);
    check_against_direct(&job);
    assert_eq!(job.progress.done, 10);
}

/// A worker on a two-body level builds the exact table once (logged with its seconds) and
/// stores it; a second worker process on the same cache directory reads it instead; both
/// results equal the direct solves.
#[test]
fn two_body_workers_share_the_table_cache() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 10);
    let client = Client::new(&url, None);
    let two_body = |seed| JobRequest {
        hq_qmax: None,
        plan: Some(vec![LevelSpec {
            n: 8,
            order: 2,
            configs: 2,
            two_body: true,
            reference_order: None,
        }]),
        ..small_job(2, seed, 2)
    };
    let run_one = |seed: u64| -> String {
        let id = client.submit(&two_body(seed)).unwrap().id;
        let worker = Command::new(CSM)
            .args(["work", "--server", &url, "--threads", "1", "--cache-dir"])
            .arg(&cache)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("csm work starts");
        let job = finished(&client, id);
        check_against_direct(&job);
        let pid = worker.id().to_string();
        assert!(
            Command::new("kill")
                .args(["-TERM", &pid])
                .status()
                .unwrap()
                .success()
        );
        let out = worker.wait_with_output().unwrap();
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let first = run_one(21);
    assert!(
        first.contains("building the two-body table")
            && first.contains("two-body table built and cached")
            && first.contains("seconds"),
        "{first}"
    );
    let second = run_one(22);
    assert!(
        second.contains("two-body table read from the cache")
            && !second.contains("building the two-body table"),
        "{second}"
    );
}
