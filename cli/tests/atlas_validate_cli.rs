//! `csm atlas validate` on a few dilute held-out points (jobs at the nodes' targets, about a
//! second each on the embedded server): the files it writes, and that an interrupted run
//! leaves its finished points on disk, marked partial.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn validate(dir: &Path, points: usize) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_csm"));
    cmd.args(["atlas", "validate", "--threads", "1", "--phi-max", "0.04"])
        .args([
            "--dense-points",
            "0",
            "--accuracy",
            "nodes",
            "--draw-seed",
            "7",
        ])
        .arg("--points")
        .arg(points.to_string())
        .arg("--db")
        .arg(dir.join("validate.sqlite"))
        .arg("--out")
        .arg(dir.join("out"));
    cmd
}

/// Data rows of `validation.csv` (one per point and coefficient).
fn rows(dir: &Path) -> usize {
    let csv = std::fs::read_to_string(dir.join("out/validation.csv")).unwrap();
    assert!(
        csv.starts_with("gamma,y,phi,seed,job,quantity,job_value"),
        "{csv}"
    );
    csv.lines().count() - 1
}

#[test]
fn a_finished_run_writes_every_point_and_a_complete_summary() {
    let dir = tempfile::tempdir().unwrap();
    let run = validate(dir.path(), 2).output().unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(rows(dir.path()), 2 * 4);
    let summary = std::fs::read_to_string(dir.path().join("out/summary.md")).unwrap();
    assert!(summary.starts_with("# Atlas validation"), "{summary}");
    assert!(!summary.contains("Partial"), "{summary}");
    assert!(summary.contains("| dt | 2 | 2 |"), "{summary}");
}

#[test]
fn an_interrupted_run_keeps_its_finished_points_marked_partial() {
    let dir = tempfile::tempdir().unwrap();
    let points = 12;
    let mut child = validate(dir.path(), points)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The files appear once the first job has finished; then the run is interrupted.
    let summary = dir.path().join("out/summary.md");
    let start = Instant::now();
    while !summary.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no job finished in 2 minutes"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "exited before a job finished"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = child.wait().unwrap();
    let text = std::fs::read_to_string(&summary).unwrap();
    let finished = rows(dir.path()) / 4;
    assert!(finished >= 1, "{text}");
    // The jobs take about a second each: the signal arrives long before the last (a run that
    // wrote nothing until its end would show all of them, or none).
    assert!(finished < points, "{text}");
    assert!(!status.success(), "an interrupted run must fail");
    assert!(
        text.starts_with(&format!(
            "**Partial: {finished} of {points} held-out jobs have succeeded**"
        )),
        "{text}"
    );
}
