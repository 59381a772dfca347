//! Hostile input for the job-spec parser (property tests): any JSON text sent as a job goes
//! through the server's own path, `http::extract::parse_json::<JobRequest>` then `job::request::normalize`. It
//! never panics; every accepted spec is valid and in range (re-checked here against the
//! documented limits, not by calling the validator again); every rejection is a 4xx naming a
//! field.

use csm_server::ApiError;
use csm_server::http::extract::parse_json;
use csm_server::job::limits::{
    MAX_BATCHES, MAX_CONFIGS, MAX_DIMENSION, MAX_LEVELS, MAX_N, MAX_ORDER, TARGET_RANGE,
};
use csm_server::job::request::normalize;
use csm_shared::service::{JobRequest, JobSpec};
use proptest::prelude::*;

/// Raw JSON texts of numbers: ordinary, boundary, huge, negative, non-integral, unrepresentable.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        (0u32..2000).prop_map(|v| v.to_string()),
        (-1e3f64..1e3).prop_map(|v| format!("{v}")),
        (0.0f64..1.0).prop_map(|v| format!("{v}")),
        Just("0".to_string()),
        Just("-0".to_string()),
        Just("1".to_string()),
        Just("2".to_string()),
        Just("0.55".to_string()),
        Just("0.5500000001".to_string()),
        Just("1e-320".to_string()),
        Just("1e308".to_string()),
        Just("1e999".to_string()),
        Just("-1e999".to_string()),
        Just("4294967295".to_string()),
        Just("4294967296".to_string()),
        Just("18446744073709551615".to_string()),
        Just("18446744073709551616".to_string()),
        Just("-1".to_string()),
        Just("2.0".to_string()),
        Just("100000".to_string()),
        Just("100001".to_string()),
    ]
}

/// Raw JSON texts of any value a field might be sent.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => number(),
        1 => Just("\"inf\"".to_string()),
        1 => Just("\"nan\"".to_string()),
        1 => Just("\"-inf\"".to_string()),
        1 => Just("null".to_string()),
        1 => Just("true".to_string()),
        1 => Just("[]".to_string()),
        1 => Just("{}".to_string()),
        1 => "\"[a-z0-9]{0,6}\"",
    ]
}

fn level() -> impl Strategy<Value = String> {
    let field = prop_oneof![
        Just("n"),
        Just("order"),
        Just("configs"),
        Just("two_body"),
        Just("reference_order"),
        Just("bogus")
    ];
    let pairs = proptest::collection::vec(
        (
            field,
            prop_oneof![3 => (1u32..600).prop_map(|v| v.to_string()), 1 => value(), 1 => Just("false".to_string())],
        ),
        0..5,
    );
    prop_oneof![
        // Well-formed levels (mostly accepted) ...
        (2u32..80, 1u32..10, 1u32..50)
            .prop_map(|(n, l, m)| format!(r#"{{"n":{n},"order":{l},"configs":{m}}}"#)),
        // Order-difference levels with two-body corrections (accepted when their base is there).
        (2u32..80, 1u32..10, 1u32..50, 1u32..10, any::<bool>()).prop_map(
            |(n, l, m, r, tb)| format!(
                r#"{{"n":{n},"order":{l},"configs":{m},"reference_order":{r},"two_body":{tb}}}"#
            )
        ),
        // ... and arbitrary objects of level fields.
        pairs.prop_map(|ps| format!(
            "{{{}}}",
            ps.iter()
                .map(|(k, v)| format!("\"{k}\":{v}"))
                .collect::<Vec<_>>()
                .join(",")
        )),
        value(),
    ]
}

fn field_value(name: &'static str) -> BoxedStrategy<String> {
    match name {
        "plan" => prop_oneof![
            4 => proptest::collection::vec(level(), 0..4).prop_map(|ls| format!("[{}]", ls.join(","))),
            1 => proptest::collection::vec(level(), 15..18).prop_map(|ls| format!("[{}]", ls.join(","))),
            1 => value(),
        ]
        .boxed(),
        "gamma" => prop_oneof![3 => (0.0f64..=1.0).prop_map(|v| v.to_string()), 1 => value()].boxed(),
        "phi" => prop_oneof![3 => (0.0f64..0.6).prop_map(|v| v.to_string()), 1 => value()].boxed(),
        "target" => prop_oneof![3 => (0.0f64..0.3).prop_map(|v| v.to_string()), 1 => value()].boxed(),
        _ => value().boxed(),
    }
}

/// A plausible job (mostly accepted), with one field now and then replaced by a hostile value.
fn near_valid() -> impl Strategy<Value = String> {
    let levels = proptest::collection::vec(
        (2u32..70, 1u32..5, 1u32..40)
            .prop_map(|(n, l, m)| format!(r#"{{"n":{n},"order":{l},"configs":{m}}}"#)),
        1..3,
    );
    let how = prop_oneof![
        (0.002f64..0.2).prop_map(|t| format!(r#""target":{t}"#)),
        levels.prop_map(|ls| format!(r#""plan":[{}]"#, ls.join(",")))
    ];
    let names = prop_oneof![
        Just("gamma"),
        Just("y"),
        Just("phi"),
        Just("target"),
        Just("seed"),
        Just("batch_size"),
        Just("plan")
    ];
    (
        0.0f64..=1.0,
        0.0f64..100.0,
        0.001f64..0.55,
        how,
        proptest::option::of(any::<u64>()),
        proptest::option::of(1u32..40),
        proptest::option::weighted(0.5, (names, value())),
    )
        .prop_map(|(g, y, phi, how, seed, batch, hostile)| {
            let mut fields = vec![
                ("gamma".to_string(), g.to_string()),
                ("y".to_string(), y.to_string()),
                ("phi".to_string(), phi.to_string()),
            ];
            let (k, v) = how.split_once(':').expect("a field");
            fields.push((k.trim_matches('"').to_string(), v.to_string()));
            fields.extend(seed.map(|s| ("seed".to_string(), s.to_string())));
            fields.extend(batch.map(|b| ("batch_size".to_string(), b.to_string())));
            if let Some((name, v)) = hostile {
                fields.retain(|(k, _)| k != name);
                fields.push((name.to_string(), v));
            }
            format!(
                "{{{}}}",
                fields
                    .iter()
                    .map(|(k, v)| format!("\"{k}\":{v}"))
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
}

/// A JSON object of job fields (each present or not, sometimes twice, with unknown ones).
fn request_text() -> impl Strategy<Value = String> {
    prop_oneof![near_valid(), any_fields()]
}

fn any_fields() -> impl Strategy<Value = String> {
    let names = [
        "gamma",
        "y",
        "phi",
        "target",
        "plan",
        "seed",
        "batch_size",
        "colour",
    ];
    let fields: Vec<BoxedStrategy<Option<(String, String)>>> = names
        .iter()
        .map(|&n| {
            let weight_absent = if n == "colour" { 6 } else { 1 };
            prop_oneof![weight_absent => Just(None), 3 => field_value(n).prop_map(move |v| Some((n.to_string(), v)))].boxed()
        })
        .collect();
    (fields, any::<bool>(), any::<u8>()).prop_map(|(fs, dup, shuffle)| {
        let mut present: Vec<(String, String)> = fs.into_iter().flatten().collect();
        if dup && let Some(first) = present.first().cloned() {
            present.push(first);
        }
        let by = shuffle as usize % present.len().max(1);
        present.rotate_left(by);
        format!(
            "{{{}}}",
            present
                .iter()
                .map(|(k, v)| format!("\"{k}\":{v}"))
                .collect::<Vec<_>>()
                .join(",")
        )
    })
}

/// The documented limits, checked independently of `job::request::normalize`.
fn assert_valid(spec: &JobSpec, text: &str) -> Result<(), TestCaseError> {
    prop_assert!((0.0..=1.0).contains(&spec.gamma), "{text}");
    prop_assert!(spec.y >= 0.0 && !spec.y.is_nan(), "{text}");
    prop_assert!(!(spec.gamma == 0.0 && spec.y == 0.0), "{text}");
    prop_assert!(spec.phi > 0.0 && spec.phi <= csm_configs::PHI_MAX, "{text}");
    if let Some(t) = spec.target {
        prop_assert!((TARGET_RANGE.0..=TARGET_RANGE.1).contains(&t), "{text}");
    }
    prop_assert!(
        !spec.plan.is_empty() && spec.plan.len() <= MAX_LEVELS,
        "{text}"
    );
    let mut total = 0u64;
    for (i, l) in spec.plan.iter().enumerate() {
        prop_assert!(
            (2..=MAX_N).contains(&l.n) && (1..=MAX_ORDER).contains(&l.order),
            "{text}"
        );
        prop_assert!(
            l.n as u64 * 3 * l.order as u64 * (l.order as u64 + 2) <= MAX_DIMENSION,
            "{text}"
        );
        prop_assert!((1..=MAX_CONFIGS).contains(&l.configs), "{text}");
        prop_assert!(
            spec.plan[..i]
                .iter()
                .all(|o| (o.n, o.order, o.two_body, o.reference_order)
                    != (l.n, l.order, l.two_body, l.reference_order)),
            "duplicate level: {text}"
        );
        // An order-difference level has its base: same N and two-body flag, the reference
        // order, at least as many configurations.
        if let Some(r) = l.reference_order {
            prop_assert!(r >= 1 && r < l.order, "{text}");
            prop_assert!(
                spec.plan.iter().any(|o| o.reference_order.is_none()
                    && o.n == l.n
                    && o.order == r
                    && o.two_body == l.two_body
                    && o.configs >= l.configs),
                "order-difference level without its base: {text}"
            );
        }
        total += l.configs as u64;
    }
    prop_assert!(total <= MAX_CONFIGS as u64, "{text}");
    prop_assert!((1..=1000).contains(&spec.batch_size), "{text}");
    prop_assert!(
        spec.plan
            .iter()
            .map(|l| l.configs.div_ceil(spec.batch_size) as u64)
            .sum::<u64>()
            <= MAX_BATCHES,
        "{text}"
    );
    // What the store keeps must round-trip (y = inf travels as "inf").
    let stored =
        serde_json::to_string(spec).map_err(|e| TestCaseError::fail(format!("{text}: {e}")))?;
    let back: JobSpec =
        serde_json::from_str(&stored).map_err(|e| TestCaseError::fail(format!("{text}: {e}")))?;
    prop_assert_eq!(&back, spec);
    Ok(())
}

fn submit(text: &str) -> Result<(), TestCaseError> {
    let outcome = parse_json::<JobRequest>(text.as_bytes())
        .and_then(|req| normalize(&req).map_err(ApiError::from));
    match outcome {
        Ok(spec) => assert_valid(&spec, text),
        Err(e) => {
            prop_assert!(e.status().is_client_error(), "{text}: {} {e}", e.status());
            let body = e.body();
            prop_assert!(
                body.field.as_deref().is_some_and(|f| !f.is_empty()),
                "{text}: no field named in {body:?}"
            );
            prop_assert!(!body.message.is_empty());
            Ok(())
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 4000, .. ProptestConfig::default() })]

    /// Objects of job fields with hostile values.
    #[test]
    fn job_objects_are_accepted_valid_or_refused_naming_a_field(text in request_text()) {
        submit(&text)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, .. ProptestConfig::default() })]

    /// Any text at all: never a panic, always a 4xx (a field is named when the text is an
    /// object, which arbitrary text rarely is).
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        if let Err(e) = parse_json::<JobRequest>(text.as_bytes()).and_then(|r| normalize(&r).map_err(ApiError::from)) {
            prop_assert!(e.status().is_client_error());
        }
    }
}

/// The generator reaches both outcomes (so the properties above are not vacuous).
#[test]
fn the_generator_reaches_acceptance_and_rejection() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let (mut ok, mut err) = (0, 0);
    for _ in 0..2000 {
        let text = request_text().new_tree(&mut runner).unwrap().current();
        match parse_json::<JobRequest>(text.as_bytes())
            .and_then(|r| normalize(&r).map_err(ApiError::from))
        {
            Ok(_) => ok += 1,
            Err(_) => err += 1,
        }
    }
    assert!(ok >= 20 && err >= 20, "accepted {ok}, refused {err}");
}
