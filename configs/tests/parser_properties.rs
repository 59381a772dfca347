//! Hostile input for the configuration-file parser (property tests): arbitrary text never
//! panics and is either a valid configuration or a typed error; valid files round-trip bit
//! for bit through the writer.

use csm_configs::Config;
use csm_configs::io::{format_config, parse_config};
use proptest::prelude::*;

fn no_overlaps(c: &Config) -> bool {
    c.check("generated").is_ok()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, .. ProptestConfig::default() })]

    /// Any text at all: an Ok result is a configuration that passes the exact overlap check
    /// and has finite coordinates; anything else is an error, never a panic.
    #[test]
    fn arbitrary_text_is_parsed_or_refused(text in "\\PC{0,300}") {
        if let Ok(c) = parse_config(&text, "fuzz") {
            prop_assert!(c.positions.iter().flatten().all(|v| v.is_finite()));
            prop_assert!(no_overlaps(&c));
        }
    }

    /// Text shaped like a configuration (header and numeric lines, with junk mixed in).
    #[test]
    fn near_miss_files_are_parsed_or_refused(
        n in 0usize..6,
        l in prop_oneof![Just("0".to_string()), Just("10".to_string()), Just("-3".to_string()), Just("nan".to_string()), Just("1.5".to_string()), "[0-9]{1,3}"],
        lines in proptest::collection::vec(prop_oneof![
            "[-0-9.e]{1,8} [-0-9.e]{1,8} [-0-9.e]{1,8}",
            Just("inf 0 0".to_string()),
            Just("1 2".to_string()),
            Just("1 2 3 4".to_string()),
            Just("".to_string()),
        ], 0..8),
    ) {
        let text = format!("{n} {l}\n{}\n", lines.join("\n"));
        if let Ok(c) = parse_config(&text, "fuzz") {
            prop_assert_eq!(c.positions.len(), n);
            prop_assert!(no_overlaps(&c));
        }
    }

    /// Valid periodic configurations (spheres on a spaced grid, jittered) round-trip exactly.
    #[test]
    fn valid_files_round_trip_bit_for_bit(
        jitter in proptest::collection::vec((-0.4f64..0.4, -0.4f64..0.4, -0.4f64..0.4), 1..20),
        box_length in 20.0f64..40.0,
    ) {
        let positions: Vec<[f64; 3]> = jitter.iter().enumerate().map(|(k, (a, b, c))| {
            [3.0 * (k % 5) as f64 + a + 1.0, 3.0 * ((k / 5) % 5) as f64 + b + 1.0, 3.0 * (k / 25) as f64 + c + 1.0]
        }).collect();
        let config = Config { box_length, positions };
        let back = parse_config(&format_config(&config), "round trip").unwrap();
        prop_assert_eq!(back.box_length.to_bits(), config.box_length.to_bits());
        for (p, q) in back.positions.iter().zip(&config.positions) {
            for a in 0..3 {
                prop_assert_eq!(p[a].to_bits(), q[a].to_bits());
            }
        }
    }
}
