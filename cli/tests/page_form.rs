//! The page's job form in a real headless browser, driven over the DevTools protocol by
//! `scripts/page_form.py` as a user would: typing a particle shows the atlas's estimate of
//! it (the same numbers as `GET /v1/estimate`), submitting creates the job, which the atlas
//! answers at once. Screenshot: `$CSM_ARTIFACT_DIR/page-form.png` (default the target
//! directory's `tmp/`).
//!
//! Without a browser or the Python package websocket-client the test is skipped with a note,
//! except under `CSM_REQUIRE_TOOLS=1` (set by `.ci/run`), where it fails.

use std::process::{Command, Stdio};

mod common;
use common::{artifact, check_screenshot, serve};
use csm_client::Client;
use csm_shared::service::{JobStatus, ResultSource};

fn tools() -> Option<&'static str> {
    let ok = |cmd: &str, args: &[&str]| {
        Command::new(cmd)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    let browser = ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|b| ok(b, &["--version"]))?;
    ok("python3", &["-c", "import websocket"]).then_some(browser)
}

#[test]
fn typing_a_particle_shows_its_estimate_and_submitting_creates_the_job() {
    let Some(browser) = tools() else {
        assert!(
            std::env::var("CSM_REQUIRE_TOOLS").as_deref() != Ok("1"),
            "CSM_REQUIRE_TOOLS=1 but no browser or no websocket-client for python3"
        );
        eprintln!("skipped: no chromium, or python3 without websocket-client");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 60);
    let shot = artifact("page-form.png");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/page_form.py");
    let out = Command::new("python3")
        .args([
            script,
            &format!("{url}/"),
            &shot.display().to_string(),
            browser,
        ])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "page_form.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let answer: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("page_form.py prints one JSON line");
    let text = answer["estimate"].as_str().unwrap();

    // What the page showed is the atlas's answer at what was typed.
    let client = Client::new(&url, None);
    let estimate = client.estimate(0.85, 15.0, 0.12, Some(0.2)).unwrap();
    for (q, v) in &estimate.coefficients {
        assert!(
            text.contains(&format!("{:.4} ± {:.4}", v.value, v.total)),
            "{q} = {v:?} not in the page's estimate: {text}"
        );
    }
    assert_eq!(estimate.job_needed, Some(false));

    // The submitted job: the typed particle, answered from the atlas, no configuration.
    let id = answer["job"].as_i64().unwrap();
    let job = client.job(id).unwrap();
    assert_eq!(job.status, JobStatus::Succeeded);
    assert_eq!(
        (job.spec.gamma, job.spec.y, job.spec.phi, job.spec.target),
        (0.85, 15.0, 0.12, Some(0.2))
    );
    assert_eq!(job.result.source, ResultSource::Atlas);
    assert_eq!(job.progress.total, 0);
    assert_eq!(
        job.result.coefficients.as_ref().unwrap().dt.value,
        estimate.coefficients["dt"].value
    );
    check_screenshot(&shot);
}
