//! `csm cache` and the disk cache seen from processes: two processes building the same table
//! at once leave one valid file; `list` and `clear` say what is there; `csm solve --two-body`
//! reads the table the first process wrote.

use std::process::Command;

fn csm(dir: &std::path::Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_csm"));
    c.arg("--cache-dir")
        .arg(dir)
        .env_remove("CSM_CACHE_DIR")
        .env("RUST_LOG", "info");
    c
}

#[test]
fn concurrent_builds_leave_one_valid_table() {
    let dir = tempfile::tempdir().unwrap();
    let children: Vec<_> = (0..2)
        .map(|_| {
            csm(dir.path())
                .args(["cache", "build", "--gamma", "0.9", "--y", "20"])
                .stdout(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in children {
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        vec![format!(
            "pair-v{}-gamma0.9-y20.bin",
            csm_physics::two_body::TABLE_FORMAT
        )],
        "one file, no temporary left"
    );
    let list = csm(dir.path()).args(["cache", "list"]).output().unwrap();
    let text = String::from_utf8_lossy(&list.stdout);
    assert!(
        list.status.success() && text.contains("gamma 0.9, y 20") && !text.contains("NOT USABLE"),
        "{text}"
    );

    // A damaged file is listed as such and rebuilt by the next build.
    let path = dir.path().join(&names[0]);
    let len = std::fs::metadata(&path).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let text = String::from_utf8_lossy(
        &csm(dir.path())
            .args(["cache", "list"])
            .output()
            .unwrap()
            .stdout,
    )
    .into_owned();
    assert!(text.contains("NOT USABLE"), "{text}");
    let out = csm(dir.path())
        .args(["cache", "build", "--gamma", "0.9", "--y", "20"])
        .output()
        .unwrap();
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("built"));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not usable"),
        "the rebuild is warned about: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::metadata(&path).unwrap().len(), len);

    let out = csm(dir.path()).args(["cache", "clear"]).output().unwrap();
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("removed 1"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn solve_two_body_builds_then_reads_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("pair.txt");
    std::fs::write(&file, "2 0\n0 0 0\n0 0 2.01\n").unwrap();
    let cache = dir.path().join("cache");
    let run = || {
        let out = csm(&cache)
            .args([
                "solve",
                "--gamma",
                "1",
                "--y",
                "inf",
                "--order",
                "3",
                "--two-body",
                "--json",
                "--config",
            ])
            .arg(&file)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (first, log1) = run();
    let (second, log2) = run();
    assert!(log1.contains("built and cached"), "{log1}");
    assert!(log2.contains("read from the cache"), "{log2}");
    let v1: serde_json::Value = serde_json::from_str(&first).unwrap();
    let v2: serde_json::Value = serde_json::from_str(&second).unwrap();
    assert_eq!(
        v1["dt"], v2["dt"],
        "the cached table gives the same numbers"
    );
}
