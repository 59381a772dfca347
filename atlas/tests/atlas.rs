//! The atlas's interpolation on synthetic nodes whose exact values are known everywhere, and
//! the embedded atlas of record's own invariants.

use std::collections::BTreeMap;

use csm_atlas::{
    Atlas, AtlasError, AtlasFile, CoordinateTable, FORMAT, MadeBy, Node, NodeGrid, NodeValue,
    Ratios, baseline, interpolated_as_ratio, node_seed,
};

/// A smooth stand-in for `Omega_t(gamma, y)`: `gamma` at y = 0, 1 at y = inf.
fn omega(gamma: f64, y: f64) -> f64 {
    if y == f64::INFINITY {
        return 1.0;
    }
    gamma + (1.0 - gamma) * (y / (2.0 + y)).powf(0.7)
}

/// The stand-in's single-particle ratios: an intrinsic-viscosity ratio that is not
/// `Omega_t^3`, so that the viscosity table is what the eta_inf baseline reads.
fn ratios(gamma: f64, y: f64) -> Ratios {
    let w = omega(gamma, y);
    Ratios {
        omega: w,
        viscosity: w * w,
    }
}

/// A smooth stand-in for a coefficient: 1 at phi = 0 and for the particle that does not
/// disturb the flow (gamma = s = 0), the hard sphere's at s = 1 and at gamma = 1; of low
/// degree in s, gamma and phi, but not of the interpolation's.
fn truth(gamma: f64, s: f64, phi: f64) -> f64 {
    let h = gamma + (1.0 - gamma) * s;
    let g = 4.0 * gamma * (1.0 - gamma) * (1.0 - s);
    1.0 - phi * h * (2.0 + 0.5 * g) + phi * phi * h * (3.0 + s * g) - 2.0 * phi.powi(3) * h
}

/// The synthetic coefficient `q`: its baseline at the particle's `Omega_t` plus the smooth
/// residual `truth - 1`, or times `truth` for a coefficient interpolated as its ratio to the
/// baseline, the same for every coefficient.
fn field(q: &str, gamma: f64, y: f64, phi: f64) -> f64 {
    let r = ratios(gamma, y);
    let w = r.omega;
    let s = if gamma >= 1.0 {
        1.0
    } else {
        (w - gamma) / (1.0 - gamma)
    };
    let (b, t) = (baseline(q, r, phi), truth(gamma, s, phi));
    if interpolated_as_ratio(q) {
        b * t
    } else {
        b + t - 1.0
    }
}

/// Synthetic nodes over the node plan's layers at full targets (no dense band).
fn synthetic(noise: f64) -> AtlasFile {
    let mut grid = NodeGrid::of_record();
    grid.dense_phis.clear();
    synthetic_on(&grid, noise)
}

fn synthetic_on(grid: &NodeGrid, noise: f64) -> AtlasFile {
    let coordinate = CoordinateTable::tabulate(|g, y| {
        let r = ratios(g, y);
        Ok::<_, ()>((r.omega, r.viscosity))
    })
    .unwrap();
    let mut nodes = Vec::new();
    let mut k = 0u64;
    for (g, y, phi) in grid.points() {
        let invisible = g == 0.0 && y == 0.0;
        let mut values = BTreeMap::new();
        for q in ["dt", "dr", "k", "eta"] {
            k += 1;
            // A deterministic "scatter" of the size of the nodes' errors.
            let wiggle = if invisible {
                0.0
            } else {
                noise * ((k * 7919 % 13) as f64 / 6.0 - 1.0)
            };
            let value = if invisible {
                1.0
            } else {
                field(q, g, y, phi) + wiggle
            };
            values.insert(
                q.to_string(),
                NodeValue {
                    value,
                    total: if invisible { 0.0 } else { noise.max(1e-12) },
                    stderr: 0.0,
                },
            );
        }
        nodes.push(Node {
            gamma: g,
            y,
            phi,
            seed: node_seed(g, y, phi, 0),
            values,
            source: if invisible {
                "exact".into()
            } else {
                "job".into()
            },
            job: None,
            targets: BTreeMap::new(),
            plan: Vec::new(),
            configurations: 0,
            solve_seconds: 0.0,
            commit: None,
            numerics: None,
        });
    }
    AtlasFile {
        format: FORMAT,
        targets: BTreeMap::new(),
        max_configs: 0,
        dense_from: grid.dense_from(),
        made_by: MadeBy {
            command: "synthetic".into(),
            server: "none".into(),
            server_build: None,
            written_at: "2026-12-24T00:00:00Z".into(),
        },
        coordinate,
        nodes,
    }
}

#[test]
fn a_smooth_function_is_interpolated_within_its_reported_error() {
    let atlas = Atlas::new(synthetic(0.0)).unwrap();
    assert_eq!(atlas.info().phi_max, 0.45);
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for i in 0..200 {
        let g = (i as f64 * 0.618_034) % 1.0;
        let y = 3.0 * ((i as f64 * 0.414_214) % 1.0) / (1.0 - (i as f64 * 0.414_214) % 1.0);
        let phi = 0.45 * ((i as f64 * 0.732_051) % 1.0);
        let e = atlas.estimate(g, y, phi, None).unwrap();
        for q in ["dt", "dr", "k", "eta"] {
            let exact = field(q, g, y, phi);
            let v = e.coefficients[q];
            worst = worst.max((v.value - exact).abs());
            // Noise-free nodes: the reported error is the leave-out measure of the
            // interpolation alone, which must cover the actual error nearly everywhere.
            if (v.value - exact).abs() <= v.total + 1e-3 * exact.abs() {
                n += 1;
            }
        }
        let sum: f64 = e.nodes.iter().map(|w| w.weight).sum();
        assert!((sum - 1.0).abs() < 1e-9, "weights sum to {sum}");
    }
    eprintln!("largest deviation {worst:.2e}, {n} of 800 within the reported error");
    assert!(worst < 0.02, "largest interpolation error {worst}");
    assert!(n >= 760, "only {n} of 800 within the reported error");
}

/// Single-particle ratios bilinear in `(gamma, t = y / (1 + y))`, so that the coordinate
/// tables read them exactly: `Omega_t = gamma + (1 - gamma) t`.
fn bilinear_ratios(g: f64, y: f64) -> Ratios {
    let (omega, viscosity) = if g >= 1.0 || y == f64::INFINITY {
        (1.0, 1.0)
    } else {
        let t = y / (1.0 + y);
        (g + (1.0 - g) * t, 1.0 - 0.8 * (1.0 - g) * (1.0 - t))
    };
    Ratios { omega, viscosity }
}

/// The synthetic nodes, with exact values `value(q, ratios, phi)` on the tables of
/// [`bilinear_ratios`].
fn exact_nodes(value: impl Fn(&str, Ratios, f64) -> f64) -> AtlasFile {
    let mut file = synthetic(0.0);
    file.coordinate = CoordinateTable::tabulate(|g, y| {
        let r = bilinear_ratios(g, y);
        Ok::<_, ()>((r.omega, r.viscosity))
    })
    .unwrap();
    for node in &mut file.nodes {
        for (q, v) in node.values.iter_mut() {
            v.value = value(q, bilinear_ratios(node.gamma, node.y), node.phi);
            v.total = 0.0;
        }
        node.source = "job".into();
    }
    file
}

/// A coefficient that is its baseline plus a residual the interpolation holds exactly (the
/// same cubic in phi for every particle), or its baseline times one plus that residual where
/// the coefficient is interpolated as its ratio (eta_inf), is reproduced exactly everywhere,
/// with no measured interpolation error: the baseline is taken at the point asked and at each
/// node, and only the residual (or the ratio) is interpolated; a ratio coefficient taken as
/// a difference, or the other way round, would leave a residual that varies across particles.
/// `Omega_t = gamma + (1 - gamma) t` is bilinear in `(gamma, t)`, so the coordinate table
/// reads it exactly.
#[test]
fn the_residual_over_the_baseline_is_what_is_interpolated() {
    let residual = |phi: f64| phi * (0.3 - phi * (0.8 - 0.5 * phi));
    let exact_of = |q: &str, r: Ratios, phi: f64| {
        if interpolated_as_ratio(q) {
            baseline(q, r, phi) * (1.0 + residual(phi))
        } else {
            baseline(q, r, phi) + residual(phi)
        }
    };
    assert!(interpolated_as_ratio("eta") && !interpolated_as_ratio("dt"));
    let file = exact_nodes(exact_of);
    let ratios = bilinear_ratios;
    let atlas = Atlas::new(file).unwrap();
    for i in 0..100 {
        let g = (i as f64 * 0.618_034) % 1.0;
        let u = (i as f64 * 0.414_214) % 1.0;
        let y = 3.0 * u / (1.0 - u);
        let phi = 0.45 * ((i as f64 * 0.732_051) % 1.0);
        let e = atlas.estimate(g, y, phi, None).unwrap();
        for (q, v) in &e.coefficients {
            let exact = exact_of(q, ratios(g, y), phi);
            assert!(
                (v.value - exact).abs() < 1e-12,
                "{q} at {g}, {y}, {phi}: {} against {exact}",
                v.value
            );
            assert!(v.total < 1e-12, "{q}: reported {}", v.total);
        }
    }
}

/// Beyond the densest nodes the atlas extrapolates Dt, Dr and eta_inf as their ratio to the
/// baseline along the line in phi through its two densest layers, and reports the line's
/// step from the densest layer as its error. A ratio linear in phi is reproduced exactly,
/// with exactly that step as the error; K is not answered there, and no answer beyond the
/// nodes stands in for a job.
#[test]
fn beyond_the_nodes_a_line_in_the_ratio_is_extrapolated_and_its_step_is_the_error() {
    let slope = -0.6;
    let ratio = |phi: f64| 1.0 + slope * phi;
    let file = exact_nodes(|q, r, phi| baseline(q, r, phi) * ratio(phi));
    let ratios = bilinear_ratios;
    let atlas = Atlas::new(file).unwrap();
    assert_eq!(atlas.info().phi_max, 0.45);
    assert_eq!(atlas.info().extrapolates_to, 0.5);
    for (g, y) in [(0.6, 10.0), (0.0, 3.0), (0.95, 100.0), (1.0, f64::INFINITY)] {
        for phi in [0.46, 0.48, 0.5] {
            let e = atlas.estimate(g, y, phi, Some(0.2)).unwrap();
            assert!(e.extrapolated);
            assert_eq!(
                e.job_needed,
                Some(true),
                "an extrapolation is never a result"
            );
            let keys: Vec<&str> = e.coefficients.keys().map(String::as_str).collect();
            assert_eq!(keys, ["dr", "dt", "eta"], "K is not extrapolated");
            for (q, v) in &e.coefficients {
                let b = baseline(q, ratios(g, y), phi);
                let exact = b * ratio(phi);
                assert!(
                    (v.value - exact).abs() < 1e-12,
                    "{q} at {g}, {y}, {phi}: {} against {exact}",
                    v.value
                );
                let step = (b * slope * (phi - 0.45)).abs();
                let reported = v.extrapolation_error.expect("beyond the nodes");
                assert!(
                    (reported - step).abs() < 1e-12,
                    "{q} at {g}, {y}, {phi}: reported {reported}, step {step}"
                );
                assert!((v.total - reported).abs() < 1e-12, "{q}: total {}", v.total);
                assert_eq!(v.met, Some(v.total <= 0.2 * v.value.abs()));
            }
        }
    }
    let inside = atlas.estimate(0.6, 10.0, 0.45, Some(1.0)).unwrap();
    assert!(!inside.extrapolated);
    assert_eq!(inside.job_needed, Some(false));
    assert_eq!(inside.coefficients.len(), 4);
    assert!(
        inside
            .coefficients
            .values()
            .all(|v| v.extrapolation_error.is_none())
    );
    assert!(matches!(
        atlas.estimate(0.6, 10.0, 0.5001, None),
        Err(AtlasError::OutOfRange { name: "phi", .. })
    ));
    // A single node layer gives no line: no extrapolation.
    let mut dilute = synthetic(0.0);
    dilute.nodes.retain(|n| n.phi <= 0.05);
    let dilute = Atlas::new(dilute).unwrap();
    assert_eq!(dilute.info().extrapolates_to, dilute.info().phi_max);
    assert!(dilute.estimate(0.6, 10.0, 0.06, None).is_err());
}

/// The dense band's nodes, at looser targets, enter no answer at or below the densest layer
/// before them: there the atlas answers exactly as without them, whatever they hold. Beyond
/// it interpolates through them (K included), extrapolates beyond the densest of them, and
/// never past the densest volume fraction a job computes.
#[test]
fn the_dense_band_s_nodes_stay_out_of_the_answers_below_it() {
    let precise = synthetic(0.0);
    let mut grid = NodeGrid::of_record();
    grid.dense_phis = vec![0.5];
    let mut dense = synthetic_on(&grid, 0.0);
    assert_eq!(dense.dense_from, Some(0.5));
    // The dense nodes off by 30 % with a 3 % error: no answer below the band may move.
    for n in dense
        .nodes
        .iter_mut()
        .filter(|n| n.phi >= 0.5 && n.source == "job")
    {
        for v in n.values.values_mut() {
            v.value *= 1.3;
            v.total = 0.03 * v.value.abs();
        }
        n.targets = [("dt", 0.03), ("k", 0.05)]
            .into_iter()
            .map(|(q, t)| (q.to_string(), t))
            .collect();
    }
    let (a, b) = (
        Atlas::new(precise).unwrap(),
        Atlas::new(dense.clone()).unwrap(),
    );
    assert_eq!(b.info().phi_max, 0.5);
    assert_eq!(b.info().dense_from, Some(0.5));
    assert_eq!(b.info().dense_node_targets["dt"], 0.03);
    assert!(
        !b.info().node_targets.contains_key("dt"),
        "the precise nodes name none"
    );
    assert_eq!(b.info().extrapolates_to, 0.55);
    for i in 0..60 {
        let g = (i as f64 * 0.618_034) % 1.0;
        let u = (i as f64 * 0.414_214) % 1.0;
        let y = 3.0 * u / (1.0 - u);
        let phi = 0.45 * ((i as f64 * 0.732_051) % 1.0);
        let (ea, eb) = (
            a.estimate(g, y, phi, None).unwrap(),
            b.estimate(g, y, phi, None).unwrap(),
        );
        assert_eq!(ea.coefficients, eb.coefficients, "at {g}, {y}, {phi}");
        assert_eq!(ea.nodes, eb.nodes, "at {g}, {y}, {phi}");
    }
    // At the densest precise layer too, the leave-out error measure included.
    let (ea, eb) = (
        a.estimate(0.93, 35.0, 0.45, None).unwrap(),
        b.estimate(0.93, 35.0, 0.45, None).unwrap(),
    );
    assert_eq!(ea.coefficients, eb.coefficients);
    // Inside the band: interpolated, K answered, through the dense nodes.
    let e = b.estimate(0.93, 35.0, 0.48, Some(0.5)).unwrap();
    assert!(!e.extrapolated);
    assert_eq!(e.coefficients.len(), 4);
    assert!(e.nodes.iter().any(|w| w.phi == 0.5 && w.weight != 0.0));
    // Beyond it the line through 0.45 and 0.50 extrapolates, up to 0.55 and no further.
    let e = b.estimate(0.93, 35.0, 0.53, None).unwrap();
    assert!(e.extrapolated);
    assert!(!e.coefficients.contains_key("k"));
    assert!(b.estimate(0.93, 35.0, 0.5501, None).is_err());
    // A dense layer nearer the bound than the reach: the bound holds.
    for n in dense.nodes.iter_mut().filter(|n| n.phi == 0.5) {
        n.phi = 0.52;
    }
    dense.dense_from = Some(0.52);
    assert_eq!(Atlas::new(dense).unwrap().info().extrapolates_to, 0.55);
}

#[test]
fn answers_at_nodes_are_the_nodes_and_the_corners_are_exact() {
    let file = synthetic(0.003);
    let atlas = Atlas::new(file.clone()).unwrap();
    for (n, node) in file.nodes.iter().enumerate().step_by(7) {
        let e = atlas.estimate(node.gamma, node.y, node.phi, None).unwrap();
        for (q, v) in &node.values {
            let got = e.coefficients[q];
            // K is answered by its layer's smoothed surface, the others by the node's job.
            let taken = atlas.interpolated_values()[n][q];
            if q != "k" {
                assert_eq!(&taken, v, "{q}: only K is smoothed");
            }
            assert_eq!(
                got.value,
                taken.value,
                "{q} at {:?}",
                (node.gamma, node.y, node.phi)
            );
            assert_eq!(got.node_error, taken.total);
            assert_eq!(got.interpolation_error, 0.0, "a node is no interpolation");
        }
    }
    // phi = 0: every coefficient 1 exactly; y = inf is the hard sphere for every gamma.
    let dilute = atlas.estimate(0.37, 4.2, 0.0, Some(0.01)).unwrap();
    assert!(
        dilute
            .coefficients
            .values()
            .all(|v| v.value == 1.0 && v.total == 0.0)
    );
    assert_eq!(dilute.job_needed, Some(false));
    let a = atlas.estimate(0.2, f64::INFINITY, 0.2, None).unwrap();
    let b = atlas.estimate(1.0, 7.0, 0.2, None).unwrap();
    assert_eq!(a.coefficients, b.coefficients);
}

#[test]
fn the_range_is_checked() {
    let atlas = Atlas::new(synthetic(0.0)).unwrap();
    for (g, y, phi, name) in [
        (1.2, 1.0, 0.1, "gamma"),
        (0.5, -1.0, 0.1, "y"),
        (0.5, f64::NAN, 0.1, "y"),
        (0.5, 1.0, 0.5001, "phi"),
        (0.5, 1.0, -0.1, "phi"),
    ] {
        match atlas.estimate(g, y, phi, None) {
            Err(AtlasError::OutOfRange { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{g} {y} {phi}: {other:?}"),
        }
    }
    // A volume fraction that not every particle has is left out: the largest one shortens
    // the range, an inner one is bridged.
    for (missing, phi_max) in [(0.45, 0.4), (0.4, 0.45)] {
        let mut partial = synthetic(0.0);
        partial
            .nodes
            .retain(|n| !(n.phi == missing && n.gamma == 0.6 && n.y == 10.0));
        assert_eq!(Atlas::new(partial).unwrap().info().phi_max, phi_max);
    }
}

#[test]
fn the_atlas_of_record_loads_and_answers_within_its_nodes() {
    let atlas = Atlas::embedded().expect("the embedded atlas parses");
    let info = atlas.info();
    assert!(info.phi_max >= 0.25, "covers at least phi 0.25");
    for node in &atlas.file().nodes {
        if node.phi > info.phi_max {
            continue;
        }
        let e = atlas.estimate(node.gamma, node.y, node.phi, None).unwrap();
        assert_eq!(e.coefficients["dt"].value, node.values["dt"].value);
        assert_eq!(e.coefficients["dt"].interpolation_error, 0.0);
        assert_eq!(
            node.seed,
            node_seed(node.gamma, node.y, node.phi, 0),
            "each node's own seed"
        );
    }
    // Its build record names every build its nodes ran under, each once.
    let commits: Vec<&str> = info
        .commit
        .as_deref()
        .expect("nodes record a commit")
        .split(", ")
        .collect();
    for node in &atlas.file().nodes {
        if let Some(c) = &node.commit {
            assert!(
                commits.contains(&c.as_str()),
                "{c} missing from {commits:?}"
            );
        }
    }
    let mut distinct = commits.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), commits.len(), "{commits:?}");
    // Between nodes every answer is finite with a positive error.
    for (g, y, phi) in [(0.45, 1.7, 0.11), (0.93, 35.0, 0.2), (0.05, 0.3, 0.08)] {
        let e = atlas.estimate(g, y, phi, None).unwrap();
        for (q, v) in &e.coefficients {
            assert!(
                v.value.is_finite() && v.value > 0.0 && v.total > 0.0,
                "{q} at {g}, {y}, {phi}: {v:?}"
            );
        }
    }
}

#[test]
fn a_format_1_file_reads_as_format_2_with_each_node_naming_its_targets() {
    let targets: BTreeMap<String, f64> = [("dt", 0.01), ("k", 0.02)]
        .into_iter()
        .map(|(q, t)| (q.to_string(), t))
        .collect();
    let mut old = synthetic(1e-4);
    old.format = 1;
    old.targets = targets.clone();
    let new = old.clone().upgraded();
    assert_eq!(new.format, 2);
    assert!(new.targets.is_empty(), "format 2 keeps targets per node");
    for n in &new.nodes {
        let want = if n.source == "job" {
            targets.clone()
        } else {
            BTreeMap::new()
        };
        assert_eq!(
            n.targets, want,
            "{} at {}, {}, {}",
            n.source, n.gamma, n.y, n.phi
        );
    }
    // A stricter node does not hide the loosest target; the old file answers as the new.
    let mut mixed = new.clone();
    mixed.nodes[1].targets.insert("k".into(), 0.01);
    assert_eq!(mixed.loosest_targets(..), targets);
    let (a, b) = (Atlas::new(old).unwrap(), Atlas::new(new).unwrap());
    assert_eq!(a.info().node_targets, targets);
    let p = (0.45, 1.7, 0.11);
    assert_eq!(
        a.estimate(p.0, p.1, p.2, None).unwrap(),
        b.estimate(p.0, p.1, p.2, None).unwrap()
    );
}

#[test]
fn a_file_without_the_viscosity_table_interpolates_eta_against_omega_cubed() {
    let with = synthetic(0.0);
    let mut without = with.clone();
    without.coordinate.viscosity.clear();
    without.format = 2;
    let (a, b) = (Atlas::new(with).unwrap(), Atlas::new(without).unwrap());
    let (g, y, phi) = (0.37, 4.2, 0.3);
    let (ea, eb) = (
        a.estimate(g, y, phi, None).unwrap(),
        b.estimate(g, y, phi, None).unwrap(),
    );
    // Only eta_inf's baseline reads the table.
    for q in ["dt", "dr", "k"] {
        assert_eq!(ea.coefficients[q].value, eb.coefficients[q].value, "{q}");
    }
    // The synthetic eta_inf is built over the table's ratio, so the file with the table
    // recovers it more closely than the one that falls back to Omega_t^3.
    let exact = field("eta", g, y, phi);
    let (da, db) = (
        (ea.coefficients["eta"].value - exact).abs(),
        (eb.coefficients["eta"].value - exact).abs(),
    );
    assert!(da < db, "with the table {da:.2e}, without {db:.2e}");
    // A viscosity table of the wrong shape is refused.
    let mut bad = synthetic(0.0);
    bad.coordinate.viscosity.pop();
    assert!(matches!(Atlas::new(bad), Err(AtlasError::Invalid(_))));
}

/// A node's systematic error (its total beyond its standard error) is alike for its
/// neighbours, so an answer between nodes carries it whole, as the weighted sum; only the
/// statistical parts, independent from seed to seed, shrink in quadrature.
#[test]
fn systematic_errors_are_carried_whole_and_statistical_ones_in_quadrature() {
    let systematic = synthetic(0.002);
    let mut statistical = systematic.clone();
    for n in &mut statistical.nodes {
        for v in n.values.values_mut() {
            v.stderr = v.total;
        }
    }
    let (sys, stat) = (
        Atlas::new(systematic).unwrap(),
        Atlas::new(statistical).unwrap(),
    );
    // Off every node in gamma, s and phi; phi's window (0.15 to 0.40) leaves out the exact
    // phi = 0.
    let (g, y, phi) = (0.52, 4.4, 0.3);
    for q in ["dt", "dr", "eta"] {
        let e = sys.estimate(g, y, phi, None).unwrap();
        let a = e.coefficients[q];
        let b = stat.estimate(g, y, phi, None).unwrap().coefficients[q];
        let norm2: f64 = e.nodes.iter().map(|w| w.weight * w.weight).sum();
        assert!(norm2 < 0.9, "{q}: the point lies between nodes ({norm2})");
        // Every node's total is 0.002 (absolute); the eta nodes are scaled by their
        // baselines' ratio, near 1 between close nodes.
        let tol = if q == "eta" { 0.1 } else { 1e-9 };
        assert!(
            (a.node_error / 0.002 - 1.0).abs() < tol,
            "{q}: systematic {:e}",
            a.node_error
        );
        assert!(
            (b.node_error / (0.002 * norm2.sqrt()) - 1.0).abs() < tol,
            "{q}: statistical {:e} against {:e}",
            b.node_error,
            0.002 * norm2.sqrt()
        );
    }
}
