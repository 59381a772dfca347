//! Several machines, one build: a worker whose numerics fingerprint differs from the server's
//! is refused at its first lease and `csm work` exits non-zero naming both builds (nothing is
//! leased to it); workers of the server's build finish a job, and the job's result, `csm
//! status` and `/metrics` name each of them with its build and what it did.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{serve, small_job, until};
use csm_client::Client;
use csm_shared::service::{BuildInfo, JobStatus, JobView};

const CSM: &str = env!("CARGO_BIN_EXE_csm");

#[test]
fn a_worker_of_another_numerics_fingerprint_is_refused_and_exits_naming_both_builds() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut config = csm_server::ServerConfig::new(
        "127.0.0.1:0".parse().unwrap(),
        dir.path().join("jobs.sqlite"),
    );
    // The server poses as a build whose numerics differ from the csm binary's.
    let ours = csm_provenance::this_build();
    config.build = BuildInfo {
        numerics: "0123456789abcdef".to_string(),
        commit: "feedfacefeedfacefeedfacefeedfacefeedface".to_string(),
        ..ours.clone()
    };
    let server = rt.block_on(csm_server::start(config)).unwrap();
    let url = format!("http://{}", server.addr);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(2, 3, 1)).unwrap().id;

    let start = Instant::now();
    let out = Command::new(CSM)
        .args([
            "work",
            "--server",
            &url,
            "--threads",
            "2",
            "--max-idle",
            "30",
        ])
        .env("RUST_LOG", "warn")
        .env("NO_COLOR", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("csm work runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "it must exit non-zero:\n{stderr}");
    // At once, not after --max-idle or a retry loop.
    assert!(start.elapsed() < Duration::from_secs(20), "{stderr}");
    for needle in [
        "refuses this worker's build",
        &format!("numerics {}", ours.numerics),
        "numerics 0123456789abcdef",
        "feedfacefeed",
    ] {
        assert!(stderr.contains(needle), "{needle:?} not in:\n{stderr}");
    }
    let job = client.job(id).unwrap();
    assert_eq!(job.status, JobStatus::Queued, "nothing was leased to it");
    let metrics = client.raw("GET", "/metrics", None).unwrap().1;
    // Each of the two lease loops is refused at its first request, and the first refusal
    // ends the process: the second loop may or may not have asked by then.
    assert!(
        metrics.contains("csm_leases_refused_total 1")
            || metrics.contains("csm_leases_refused_total 2"),
        "{metrics}"
    );
    rt.block_on(server.shutdown()).unwrap();
}

#[test]
fn a_finished_job_names_its_workers_and_their_builds() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 30);
    let client = Client::new(&url, None);
    let id = client.submit(&small_job(8, 5, 1)).unwrap().id;
    let workers: Vec<_> = ["lab-a", "lab-b"]
        .iter()
        .map(|name| {
            Command::new(CSM)
                .args([
                    "work",
                    "--server",
                    &url,
                    "--threads",
                    "1",
                    "--max-idle",
                    "2",
                ])
                .args(["--name", name])
                .env("RUST_LOG", "warn")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .expect("csm work starts")
        })
        .collect();
    let job: JobView = until("the job to finish", Duration::from_secs(120), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(job.status, JobStatus::Succeeded, "{:?}", job.error);
    for mut w in workers {
        assert!(
            w.wait().unwrap().success(),
            "a worker exits 0 at --max-idle"
        );
    }
    let p = &job.result.provenance;
    let ours = csm_provenance::this_build();
    assert_eq!(p.build.as_ref(), Some(&ours));
    assert_eq!(p.worker_builds, vec![ours.clone()]);
    let merged: u64 = p.workers.iter().map(|w| w.batches).sum();
    let configs: u64 = p.workers.iter().map(|w| w.configurations).sum();
    assert_eq!((merged, configs), (8, 8), "{:?}", p.workers);
    for w in &p.workers {
        assert!(["lab-a", "lab-b"].contains(&w.worker.as_str()), "{w:?}");
        assert_eq!(w.build.as_ref(), Some(&ours));
        assert_eq!(w.retries, 0, "{w:?}");
        assert!(w.host.is_some());
    }
    let solve: f64 = p.workers.iter().map(|w| w.solve_seconds).sum();
    let level_seconds = job.result.levels[0].solve_seconds;
    assert!((solve - level_seconds).abs() <= 1e-9 * level_seconds.max(1.0));

    let status = Command::new(CSM)
        .args(["status", &id.to_string(), "--server", &url])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success(), "{text}");
    assert!(
        text.contains(&format!("server build: {}", ours.describe())),
        "{text}"
    );
    assert!(
        text.contains(&format!("workers ({}):", p.workers.len())),
        "{text}"
    );
    for w in &p.workers {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(&w.worker))
            .unwrap_or_else(|| panic!("no line for {} in\n{text}", w.worker));
        assert!(
            line.contains(&ours.describe()) && line.contains(&format!(" {} ", w.batches)),
            "{line}"
        );
    }
    let metrics = client.raw("GET", "/metrics", None).unwrap().1;
    let merged_in_metrics: u64 = metrics
        .lines()
        .filter(|l| l.starts_with("csm_worker_batches_total{"))
        .map(|l| l.rsplit(' ').next().unwrap().parse::<u64>().unwrap())
        .sum();
    assert_eq!(merged_in_metrics, 8, "{metrics}");
}
