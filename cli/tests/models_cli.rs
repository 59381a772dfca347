//! `csm models`: the closed-form models against a small sample of our precise values
//! (`cli/tests/data/models_precise_sample.csv`, taken from the reproduction run: hard spheres
//! and gamma = 0.9, y = 10 on the published grid, gamma = 0, y = 100 and the invisible
//! particle gamma = y = 0 at a few phi), and the errors on bad input.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

const SAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/models_precise_sample.csv"
);

fn csm_models(input: &Path, out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_csm"))
        .args(["models", "--precise"])
        .arg(input)
        .arg("--out")
        .arg(out)
        .output()
        .expect("running csm")
}

/// `models.csv` as maps from column name to field.
fn read_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            assert_eq!(fields.len(), header.len(), "{l}");
            header
                .iter()
                .cloned()
                .zip(fields.iter().map(|f| f.to_string()))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|_| panic!("{col} = {:?}", row[col]))
}

#[test]
fn models_on_the_sample_write_the_table_heat_maps_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("models");
    let run = csm_models(Path::new(SAMPLE), &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows = read_rows(&out.join("models.csv"));
    // 13 state points (5 hard-sphere, 3 at gamma 0.9, 3 at gamma 0 y 100, 2 invisible):
    // hydrodynamic radius Dt, K 13 each and eta 11 (none at gamma_h = 0 < 0.7), the two
    // effective-hard-sphere models 3 x 13 each, Stokes-Einstein 13; the atlas all four
    // coefficients at the points within its range in phi.
    let phi_max = atlas_phi_max();
    let phis = [
        0.05, 0.25, 0.05, 0.15, 0.25, 0.05, 0.15, 0.25, 0.35, 0.45, 0.05, 0.25, 0.45,
    ];
    let covered = phis.iter().filter(|&&p| p <= phi_max).count();
    assert!(covered >= 10, "the atlas of record reaches phi 0.25");
    assert_eq!(
        rows.len(),
        13 + 13 + 11 + 39 + 39 + 13 + 4 * covered,
        "phi_max {phi_max}"
    );
    let count = |model: &str| rows.iter().filter(|r| r["model"] == model).count();
    assert_eq!(count("hydrodynamic-radius"), 37);
    assert_eq!(count("hard-sphere-b"), 39);
    assert_eq!(count("hard-sphere-ah"), 39);
    assert_eq!(count("stokes-einstein"), 13);
    assert_eq!(count("atlas"), 4 * covered);

    // The atlas's rows are its answers (`csm estimate`), with its own total error, and the
    // agreement column is the held-out validation's rule; closed forms state no error.
    for r in &rows {
        if r["model"] != "atlas" {
            assert!(r["model_total"].is_empty() && r["within_model_and_our_error"].is_empty());
            continue;
        }
        let (value, total) = estimate(&r["gamma"], &r["y"], &r["phi"], &r["quantity"]);
        assert!((num(r, "model_value") - value).abs() < 1e-6, "{r:?}");
        assert!((num(r, "model_total") - total).abs() < 1e-6, "{r:?}");
        let deviation = (num(r, "model_value") - num(r, "ours")).abs();
        let combined = num(r, "model_total").hypot(num(r, "ours_total"));
        if (deviation - combined).abs() > 1e-5 {
            assert_eq!(
                r["within_model_and_our_error"],
                (deviation <= combined).to_string(),
                "{r:?}"
            );
        }
        // The invisible particle's nodes are exact.
        if r["gamma"] == "0" && r["y"] == "0" {
            assert_eq!((num(r, "model_value"), num(r, "model_total")), (1.0, 0.0));
        }
    }

    // gamma_h = Omega_t of gamma 0.9, y 10.
    let r = rows
        .iter()
        .find(|r| r["gamma"] == "0.9" && r["y"] == "10")
        .unwrap();
    assert!((num(r, "gamma_h") - 0.922654).abs() < 1e-6);

    // The relative errors are what they say (every column has six decimals, so the quotient
    // of the printed values is good to about 1e-6 / value).
    for r in &rows {
        let (m, o) = (num(r, "model_value"), num(r, "ours"));
        let e = num(r, "relative_error");
        assert!((e - (m - o) / o).abs() < 1e-6 + 1e-6 / o, "{r:?}");
        if !r["published"].is_empty() {
            let p = num(r, "published");
            let e = num(r, "relative_error_published");
            assert!((e - (m - p) / p).abs() < 1e-6 + 1e-6 / p, "{r:?}");
        }
    }

    // Hard spheres (gamma = 1): the hydrodynamic-radius model is the effective-hard-sphere
    // model for Dt and K, and the hard-sphere fits agree with our values at phi <= 0.25 (a fit
    // to multipole data: 3 % for Dt and eta, 5 % for K; measured: 0.44 %, 0.46 %, 1.97 %).
    let find = |model: &str, q: &str, phi: &str| {
        rows.iter()
            .find(|r| {
                r["model"] == model && r["quantity"] == q && r["gamma"] == "1" && r["phi"] == phi
            })
            .unwrap_or_else(|| panic!("no {model} {q} row at phi {phi}"))
    };
    for phi in ["0.05", "0.15", "0.25", "0.35", "0.45"] {
        for q in ["Dt", "K"] {
            assert_eq!(
                find("hydrodynamic-radius", q, phi)["model_value"],
                find("hard-sphere-b", q, phi)["model_value"]
            );
        }
        for q in ["Dt", "K", "eta"] {
            assert_eq!(
                find("hard-sphere-ah", q, phi)["model_value"],
                find("hard-sphere-b", q, phi)["model_value"]
            );
        }
    }
    for phi in ["0.05", "0.15", "0.25"] {
        for (q, tolerance) in [("Dt", 0.03), ("eta", 0.03), ("K", 0.05)] {
            let r = find("hard-sphere-b", q, phi);
            let e = num(r, "relative_error");
            assert!(e.abs() < tolerance, "{q} at phi {phi}: {e}");
        }
    }
    // The invisible particle (gamma = y = 0) has no hydrodynamic radius: everything is 1.
    for r in rows
        .iter()
        .filter(|r| r["model"] == "hard-sphere-ah" && r["gamma"] == "0" && r["y"] == "0")
    {
        assert_eq!(num(r, "model_value"), 1.0);
    }

    // One heat map per (model, quantity).
    let maps = [
        "atlas_Dt",
        "atlas_Dr",
        "atlas_K",
        "atlas_eta",
        "hydrodynamic-radius_Dt",
        "hydrodynamic-radius_K",
        "hydrodynamic-radius_eta",
        "hard-sphere-b_Dt",
        "hard-sphere-b_K",
        "hard-sphere-b_eta",
        "hard-sphere-ah_Dt",
        "hard-sphere-ah_K",
        "hard-sphere-ah_eta",
        "stokes-einstein_Dt",
    ];
    for name in maps {
        let svg = std::fs::read_to_string(out.join(format!("{name}.svg")))
            .unwrap_or_else(|e| panic!("{name}.svg: {e}"));
        assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("|error| &lt; 1 %"), "{name}: legend");
        assert!(svg.contains("φ = 0.45"), "{name}: columns");
        assert!(svg.contains("γ = 0.9, y = 10"), "{name}: rows");
    }
    let svgs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(svgs, maps.len());
    let hr_eta = std::fs::read_to_string(out.join("hydrodynamic-radius_eta.svg")).unwrap();
    assert_eq!(hr_eta.matches(">n/a<").count(), 2);

    // The summary, written and printed.
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert_eq!(summary, String::from_utf8_lossy(&run.stdout));
    assert_eq!(summary.matches("\n## ").count(), maps.len());
    assert!(summary.contains("- within 1 %: "));
    assert!(summary.contains("- region within 5 %: "));
    assert!(summary.contains("- fails (> 5 %): "));
    assert!(summary.contains("2 more where the model gives no value"));
    assert!(summary.contains("- within its own total error combined with ours: "));
    let atlas_dt = std::fs::read_to_string(out.join("atlas_Dt.svg")).unwrap();
    assert_eq!(atlas_dt.matches(">n/a<").count(), 13 - covered);
}

/// `csm estimate --json` at a point: the coefficient's value and total error.
fn estimate_json(gamma: &str, y: &str, phi: &str) -> serde_json::Value {
    let run = Command::new(env!("CARGO_BIN_EXE_csm"))
        .args([
            "estimate", "--json", "--gamma", gamma, "--y", y, "--phi", phi,
        ])
        .output()
        .expect("running csm estimate");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_slice(&run.stdout).expect("the estimate's JSON")
}

fn estimate(gamma: &str, y: &str, phi: &str, quantity: &str) -> (f64, f64) {
    let e = estimate_json(gamma, y, phi);
    let c = &e["coefficients"][quantity.to_lowercase()];
    (c["value"].as_f64().unwrap(), c["total"].as_f64().unwrap())
}

/// The largest phi of the embedded atlas of record.
fn atlas_phi_max() -> f64 {
    estimate_json("1", "0", "0.05")["atlas"]["phi_max"]
        .as_f64()
        .unwrap()
}

#[test]
fn no_atlas_compares_the_closed_forms_only() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("models");
    let run = Command::new(env!("CARGO_BIN_EXE_csm"))
        .args(["models", "--no-atlas", "--precise", SAMPLE, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows = read_rows(&out.join("models.csv"));
    assert_eq!(rows.len(), 13 + 13 + 11 + 39 + 39 + 13);
    assert!(rows.iter().all(|r| r["model"] != "atlas"));
    assert!(!out.join("atlas_Dt.svg").exists());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.starts_with("# Closed-form models against our precise values"));
    assert!(summary.contains("No atlas compared."));
    assert!(summary.contains("the Dr rows of the input are not compared."));
    assert!(!summary.contains("## The atlas"));
}

fn write_input(dir: &Path, body: &str) -> std::path::PathBuf {
    let path = dir.join("precise.csv");
    std::fs::write(&path, body).unwrap();
    path
}

#[test]
fn infinite_y_and_empty_published_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_input(
        dir.path(),
        "quantity,y,gamma,phi,value,total,published\n\
         Dt,inf,0.5,0.15,0.726229,0.0013,\n\
         K,inf,0.5,0.15,0.370161,0.0025,\n\
         eta,inf,0.5,0.15,1.525788,0.0012,\n",
    );
    let out = dir.path().join("out");
    let run = csm_models(&input, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let rows = read_rows(&out.join("models.csv"));
    // The closed forms' 3 + 3 + 3 + 1, and the atlas's three (y = inf is the hard sphere).
    assert_eq!(rows.len(), 3 + 3 + 3 + 1 + 3);
    for r in &rows {
        assert_eq!(r["y"], "inf");
        assert_eq!(num(r, "gamma_h"), 1.0);
        assert!(r["published"].is_empty() && r["relative_error_published"].is_empty());
    }
}

#[test]
fn bad_input_is_refused_with_a_clear_error() {
    let header = "quantity,y,gamma,phi,value,total,published\n";
    let cases = [
        (
            "quantity,y,gamma,phi,value,published\nDt,10,0.9,0.05,0.93,0.935\n".to_string(),
            "missing column(s) total",
        ),
        (
            format!("{header}Dx,10,0.9,0.05,0.93,0.001,0.935\n"),
            "unknown quantity \"Dx\"",
        ),
        (
            format!("{header}Dt,10,0.9,0.05,inf,0.001,0.935\n"),
            "column value is not finite",
        ),
        (
            format!("{header}Dt,10,0.9,0.05,0.93,NaN,0.935\n"),
            "column total is NaN",
        ),
        (
            format!("{header}Dt,10,0.9,0.05,0.93,0.001,abc\n"),
            "column published is not a number",
        ),
        (
            format!("{header}Dt,10,1.5,0.05,0.93,0.001,\n"),
            "gamma = 1.5 is outside [0, 1]",
        ),
        (
            format!("{header}Dt,10,0.9,0.05,0.93,0.001,\nDt,10,0.9,0.05,0.94,0.001,\n"),
            "appears twice",
        ),
        (header.to_string(), "no data rows"),
    ];
    for (body, message) in cases {
        let dir = tempfile::tempdir().unwrap();
        let input = write_input(dir.path(), &body);
        let run = csm_models(&input, &dir.path().join("out"));
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{body}: {stderr}");
        assert!(stderr.contains(message), "{body}: {stderr}");
        assert!(stderr.contains("precise.csv"), "{body}: {stderr}");
    }
    // A missing file.
    let dir = tempfile::tempdir().unwrap();
    let run = csm_models(&dir.path().join("none.csv"), &dir.path().join("out"));
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("none.csv"));
}
