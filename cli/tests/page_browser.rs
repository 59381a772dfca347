//! The web page in a real headless browser (Debian's Chromium, installed by `.ci/run`) against
//! a live `csm serve` with one finished job and one running job: the rendered DOM shows the
//! finished job's values, the running job's partial means, the workers seen, the per-level
//! table and one running-mean plot per coefficient; a screenshot is saved as an artifact
//! (`$CSM_ARTIFACT_DIR/page.png`, default the target directory's `tmp/`).
//!
//! Without a browser on PATH the test is skipped with a note, except under
//! `CSM_REQUIRE_TOOLS=1` (set by `.ci/run`), where it fails.

use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{artifact, check_screenshot, serve, small_job, until, work};
use csm_client::Client;
use csm_shared::service::{JobRequest, JobStatus, JobView, LevelSpec};

fn browser() -> Option<&'static str> {
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| {
            Command::new(b)
                .arg("--version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        })
}

fn plan(levels: &[(u32, u32, u32, Option<u32>)], seed: u64) -> JobRequest {
    JobRequest {
        plan: Some(
            levels
                .iter()
                .map(|&(n, order, configs, reference_order)| LevelSpec {
                    n,
                    order,
                    configs,
                    two_body: false,
                    reference_order,
                })
                .collect(),
        ),
        ..small_job(0, seed, 2)
    }
}

/// The DOM after the page's scripts ran (`--dump-dom`), or a screenshot.
fn chromium(browser: &str, url: &str, extra: &[String]) -> String {
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--virtual-time-budget=8000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("the browser runs");
    assert!(
        out.status.success(),
        "{browser} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn five(v: f64) -> String {
    format!("{v:.5}")
}

#[test]
fn the_page_renders_jobs_levels_workers_and_plots_in_a_real_browser() {
    let Some(browser) = browser() else {
        assert!(
            std::env::var("CSM_REQUIRE_TOOLS").is_err(),
            "a headless browser is required (apt-get install chromium)"
        );
        eprintln!("skipped: no chromium on PATH (apt-get install chromium)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 600);
    let client = Client::new(&url, None);

    // A finished job: a base level and an order difference.
    let done_id = client
        .submit(&JobRequest {
            quantities: Some(vec!["H(q)".to_string()]),
            hq_qmax: Some(6.0),
            ..plan(&[(8, 2, 6, None), (8, 3, 4, Some(2))], 3)
        })
        .unwrap()
        .id;
    let w = work(&url, 0);
    let done: JobView = until("the first job to finish", Duration::from_secs(120), || {
        client.job(done_id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(done.status, JobStatus::Succeeded, "{:?}", done.error);
    drop(w);

    // A running job: the worker is stopped after a few batches, one lease left open.
    let running_id = client.submit(&plan(&[(27, 2, 400, None)], 4)).unwrap().id;
    let w = work(&url, 0);
    until(
        "the second job to make progress",
        Duration::from_secs(120),
        || client.job(running_id).ok().filter(|j| j.progress.done >= 4),
    );
    drop(w);
    let running = client.job(running_id).unwrap();
    assert_eq!(running.status, JobStatus::Running);
    assert!(running.progress.done < running.progress.total);

    let dom = chromium(
        browser,
        &format!("{url}/#job={done_id}"),
        &["--dump-dom".into()],
    );
    let c = done.result.coefficients.as_ref().expect("coefficients");
    for (name, e) in [("dt", &c.dt), ("dr", &c.dr), ("k", &c.k)] {
        assert!(
            dom.contains(&five(e.value)) && dom.contains(&five(e.stderr.unwrap())),
            "the page does not show {name} = {} ± {:?}:\n{dom}",
            e.value,
            e.stderr
        );
        assert!(
            dom.contains(&five(e.systematic.unwrap())),
            "{name}'s systematic error"
        );
    }
    assert!(
        dom.contains("succeeded") && dom.contains("running"),
        "statuses"
    );
    assert!(dom.contains("so far"), "the running job's partial means");
    let base = running.result.levels[0].dt.unwrap();
    assert!(
        dom.contains(&five(base.mean)),
        "the running job's Dt so far"
    );
    assert!(
        dom.contains("Workers seen in the last 60 s: "),
        "workers:\n{dom}"
    );
    // The detail of the finished job: its levels and four running-mean plots over its base
    // level's six configurations.
    assert!(dom.contains("(difference)"), "the per-level table");
    for name in ["Dt/D0t", "Dr/D0r", "K", "eta_inf/eta0"] {
        assert!(
            dom.contains(&format!(
                "<svg class=\"plot\" data-name=\"{name}\" data-count=\"6\""
            )),
            "no plot of {name} over 6 configurations"
        );
    }
    assert!(
        dom.contains("<polygon class=\"band\""),
        "the standard-error band"
    );
    // The finished job asked for H(q): its peak, Dc and GSE ratio, and the H(q) chart.
    let hq = done.result.hq.as_ref().expect("H(q) of the finished job");
    assert!(
        dom.contains("Hydrodynamic function") && dom.contains("<svg class=\"hq\""),
        "the H(q) section"
    );
    assert!(
        dom.contains(&format!("{:.4}", hq.dc.as_ref().unwrap().value)),
        "Dc in the H(q) section"
    );

    // ... and the workers that computed it: each with its build, batches and retries.
    let fleet = &done.result.provenance.workers;
    assert!(!fleet.is_empty(), "the finished job names its workers");
    assert!(
        dom.contains("<table class=\"fleet\">"),
        "the workers' table:\n{dom}"
    );
    for w in fleet {
        let b = w.build.as_ref().expect("a recorded build");
        assert!(
            dom.contains(&format!("<tr class=\"fleet-worker\"><td>{}</td>", w.worker))
                && dom.contains(&b.commit[..12.min(b.commit.len())])
                && dom.contains(&format!(
                    "<td>{}</td><td>{}</td>",
                    w.batches, w.configurations
                )),
            "worker {w:?} on the page:\n{dom}"
        );
    }

    let shot = artifact("page.png");
    chromium(
        browser,
        &format!("{url}/#job={running_id}"),
        &[
            "--window-size=1300,1500".into(),
            format!("--screenshot={}", shot.display()),
        ],
    );
    check_screenshot(&shot);
    // The finished job's detail down to its workers' table.
    let shot = artifact("page-workers.png");
    chromium(
        browser,
        &format!("{url}/#job={done_id}"),
        &[
            "--window-size=1300,2000".into(),
            format!("--screenshot={}", shot.display()),
        ],
    );
    check_screenshot(&shot);
}
