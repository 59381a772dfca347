//! Generator contract: input checks, reproducibility, hard-sphere constraint, file round trip.
use csm_configs::{
    Config, ConfigError, PHI_MAX, box_edge, find_overlap, format_config, generate, parse_config,
    read_config, write_config,
};

#[test]
fn same_inputs_give_identical_bits_and_other_indices_differ() {
    let a = generate(42, 3, 64, 0.35).unwrap();
    let b = generate(42, 3, 64, 0.35).unwrap();
    assert_eq!(a.config, b.config);
    assert_eq!(a.report, b.report);
    let bits = |c: &Config| {
        c.positions
            .iter()
            .flat_map(|p| p.map(f64::to_bits))
            .collect::<Vec<u64>>()
    };
    assert_eq!(bits(&a.config), bits(&b.config));
    assert_ne!(
        bits(&a.config),
        bits(&generate(42, 4, 64, 0.35).unwrap().config)
    );
    assert_ne!(
        bits(&a.config),
        bits(&generate(43, 3, 64, 0.35).unwrap().config)
    );
}

#[test]
fn generated_configurations_satisfy_the_hard_sphere_constraint() {
    for &(n, phi) in &[
        (1, 0.3),
        (1, 0.5),
        (2, 0.3),
        (4, 0.45),
        (5, 0.3),
        (12, 0.4),
        (30, 0.5),
        (100, 0.05),
        (300, 0.45),
        (500, 0.52),
    ] {
        let g = generate(9, 0, n, phi).unwrap_or_else(|e| panic!("N = {n}, phi = {phi}: {e}"));
        let c = &g.config;
        assert_eq!(c.n(), n);
        assert_eq!(c.box_length, box_edge(n, phi));
        assert!(
            c.positions
                .iter()
                .all(|p| p.iter().all(|&x| (0.0..c.box_length).contains(&x)))
        );
        // Exact: tolerance 0, every minimum-image distance >= 2.
        assert_eq!(
            find_overlap(&c.positions, c.box_length, 0.0),
            None,
            "N = {n}, phi = {phi}"
        );
        assert_eq!(
            g.warnings.is_empty(),
            phi <= 0.494,
            "N = {n}, phi = {phi}: {:?}",
            g.warnings
        );
    }
}

#[test]
fn metastable_fluid_is_generated_with_a_warning() {
    let g = generate(1, 0, 108, PHI_MAX).unwrap();
    assert_eq!(
        find_overlap(&g.config.positions, g.config.box_length, 0.0),
        None
    );
    assert!(g.warnings[0].contains("metastable"), "{:?}", g.warnings);
}

#[test]
fn bad_requests_are_refused_with_clear_errors() {
    for phi in [0.0, -0.1, 0.5501, f64::NAN, f64::INFINITY] {
        let e = generate(0, 0, 10, phi).unwrap_err();
        assert!(matches!(e, ConfigError::PhiOutOfRange { .. }), "{phi}: {e}");
        assert!(e.to_string().contains("0 < phi <= 0.55"), "{e}");
    }
    for n in [0, 2001] {
        let e = generate(0, 0, n, 0.3).unwrap_err();
        assert!(matches!(e, ConfigError::CountOutOfRange { .. }), "{e}");
    }
    // One sphere above pi/6 would overlap its own image.
    assert!(matches!(
        generate(0, 0, 1, 0.54).unwrap_err(),
        ConfigError::CompressionStalled { .. }
    ));
}

#[test]
fn files_round_trip_bit_for_bit() {
    let g = generate(5, 1, 50, 0.3).unwrap();
    let dir = std::env::temp_dir().join(format!("csm-configs-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("config_000001.txt");
    write_config(&path, &g.config).unwrap();
    let back = read_config(&path).unwrap();
    assert_eq!(back, g.config);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with(&format!("50 {}\n", g.config.box_length)));
    assert_eq!(text.lines().count(), 51);
    std::fs::remove_dir_all(&dir).unwrap();
    // Unbounded fluid.
    let c = parse_config("2 0\n0 0 0\n2 0 0\n", "t").unwrap();
    assert!(!c.is_periodic());
    assert_eq!(format_config(&c), "2 0\n0 0 0\n2 0 0\n");
}

#[test]
fn malformed_and_overlapping_files_are_rejected() {
    let cases: &[(&str, &str)] = &[
        ("", "empty file"),
        ("2\n0 0 0\n3 0 0\n", "expected `N L`"),
        ("x 10\n0 0 0\n", "not a non-negative integer"),
        ("0 10\n", "at least one sphere"),
        ("1 -3\n0 0 0\n", "negative"),
        ("1 nan\n0 0 0\n", "not finite"),
        ("2 10\n0 0 0\n", "only 1 sphere lines"),
        ("1 10\n0 0 0\n1 1 1\n", "more sphere lines"),
        ("1 10\n0 0\n", "three coordinates"),
        ("1 10\n0 a 0\n", "not a number"),
        ("1 10\n0 inf 0\n", "not finite"),
        ("1 1.5\n0 0 0\n", "own periodic image"),
        ("2 10\n0 0 0\n1.9 0 0\n", "overlap"),
        // Minimum image: 0.5 and 9.0 are 1.5 apart through the boundary.
        ("2 10\n0.5 0 0\n9 0 0\n", "overlap"),
    ];
    for (text, expect) in cases {
        let e = parse_config(text, "test.txt").unwrap_err();
        assert!(e.to_string().contains(expect), "{text:?}: {e}");
        assert!(e.to_string().contains("test.txt"), "{e}");
    }
    // Touching pairs and overlaps inside the stated tolerance are accepted.
    assert!(parse_config("2 10\n0 0 0\n2 0 0\n", "t").is_ok());
    assert!(parse_config("2 0\n0 0 0\n1.9999999999 0 0\n", "t").is_ok());
    assert!(parse_config("2 0\n0 0 0\n1.99999999 0 0\n", "t").is_err());
    assert!(matches!(
        read_config(std::path::Path::new("/nonexistent/c.txt")),
        Err(ConfigError::Io { .. })
    ));
}
