//! `csm reproduce`: a tiny run (no two-body tables, so it stays fast) writes the table beside
//! the published values, the per-configuration file and the figures, and resumes.

use std::process::Command;

fn csm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_csm"))
        .args(args)
        .output()
        .expect("running csm")
}

#[test]
fn reproduce_writes_the_table_and_figures_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rep");
    let out_s = out.to_str().unwrap();
    let args = [
        "reproduce",
        "--gamma",
        "0.9",
        "--y",
        "10",
        "--phi",
        "0.05",
        "--n",
        "8",
        "--configs",
        "4",
        "--series-configs",
        "2",
        "--order",
        "2",
        "--high-order",
        "3",
        "--no-two-body",
        "--out",
        out_s,
    ];
    let run = csm(&args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let table = std::fs::read_to_string(out.join("reproduce.csv")).unwrap();
    let rows: Vec<&str> = table.lines().skip(1).collect();
    assert_eq!(rows.len(), 4, "{table}");
    // The published values of (y 10, gamma 0.9, phi 0.05), Table I of Abade et al. 2012.
    for (q, published) in [
        ("Dt", "0.935"),
        ("Dr", "0.983"),
        ("K", "0.749"),
        ("eta", "1.11"),
    ] {
        let row = rows
            .iter()
            .find(|r| r.starts_with(&format!("{q},")))
            .unwrap_or_else(|| panic!("no {q} row"));
        let fields: Vec<&str> = row.split(',').collect();
        assert_eq!(
            fields[4].parse::<f64>().unwrap(),
            published.parse::<f64>().unwrap(),
            "{row}"
        );
        let ours: f64 = fields[5].parse().unwrap();
        assert!(ours.is_finite() && ours > 0.0, "{row}");
    }
    let configs = std::fs::read_to_string(out.join("configurations.csv")).unwrap();
    assert_eq!(
        configs.lines().count(),
        // The header, 4 configurations at the base order, 1 with the 2 higher orders.
        1 + 4 + 2,
        "one row per configuration and order:\n{configs}"
    );
    for q in ["Dt", "Dr", "K", "eta"] {
        let svg =
            std::fs::read_to_string(out.join("figures").join(format!("{q}_y10.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("published"), "{q}");
    }
    // A second run finds the point done and adds nothing.
    let again = csm(&args);
    assert!(again.status.success());
    assert_eq!(
        std::fs::read_to_string(out.join("reproduce.csv")).unwrap(),
        table
    );
    // Bad input is refused with a message.
    let bad = csm(&["reproduce", "--phi", "0.33", "--out", out_s]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no published entry"));
}
