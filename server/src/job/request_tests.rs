//! Tests of the request normalization and of the rounds' rules on the plans it makes.

use super::*;
use crate::job::rounds::{Round, judge, next_round};
use csm_shared::service::{Coefficients, Estimate, Partial};

fn req(json: &str) -> JobRequest {
    serde_json::from_str(json).unwrap()
}

#[test]
fn target_plan_and_batches() {
    // The planner's choice: two-body base level, differences on a subset, the pilot's
    // smallest counts at least, and the reason recorded.
    let s = normalize(&req(r#"{"gamma":0.9,"y":10,"phi":0.25,"target":0.01}"#)).unwrap();
    let choice = s
        .planner
        .as_ref()
        .expect("a target job records the planner's choice");
    let a = &choice.alternatives[choice.chosen];
    assert_eq!(s.plan.len(), (a.high_order - a.base_order + 1) as usize);
    assert_eq!(
        s.plan[0],
        LevelSpec {
            n: a.n,
            order: a.base_order,
            configs: s.plan[0].configs,
            two_body: true,
            reference_order: None
        }
    );
    assert!(s.plan[0].configs >= TARGET_MIN_CONFIGS);
    let last = s.plan.last().unwrap();
    assert_eq!(last.order, a.high_order);
    assert_eq!(last.reference_order, Some(a.base_order));
    assert!(last.configs >= TARGET_MIN_SERIES_CONFIGS && last.configs <= s.plan[0].configs);
    assert!(!choice.reason.is_empty());
    for (json, field) in [
        (
            r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_cpu_seconds":0.5}"#,
            "max_cpu_seconds",
        ),
        (
            r#"{"gamma":0.9,"y":10,"phi":0.2,"plan":[{"n":8,"order":2,"configs":2}],"max_cpu_seconds":60}"#,
            "max_cpu_seconds",
        ),
    ] {
        let e = normalize(&req(json)).unwrap_err();
        assert_eq!(Some(e.field.as_str()), Some(field), "{json}");
    }
    let s = normalize(&req(r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01}"#)).unwrap();
    assert_eq!(s.seed, default_seed(s.gamma, s.y, s.phi));
    assert_eq!(s.max_configs, Some(TARGET_DEFAULT_MAX_CONFIGS));
    assert!(s.batch_size >= 1 && s.batch_size <= 8, "{}", s.batch_size);
    for (json, field) in [
        (
            r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_configs":8}"#,
            "max_configs",
        ),
        (
            r#"{"gamma":0.9,"y":10,"phi":0.2,"plan":[{"n":8,"order":2,"configs":2}],"max_configs":64}"#,
            "max_configs",
        ),
    ] {
        let e = normalize(&req(json)).unwrap_err();
        assert_eq!(Some(e.field.as_str()), Some(field), "{json}");
    }
}

/// `target`, `targets` and `quantities` make one target per judged coefficient.
#[test]
fn per_coefficient_targets() {
    let spec = |json: &str| normalize(&req(json)).map(|s| s.targets);
    let base = r#""gamma":0.9,"y":10,"phi":0.2"#;
    let map = |pairs: &[(&str, f64)]| -> BTreeMap<String, f64> {
        pairs.iter().map(|(q, t)| (q.to_string(), *t)).collect()
    };
    assert_eq!(
        spec(&format!(r#"{{{base},"targets":{{"dt":0.005,"k":0.02}}}}"#)).unwrap(),
        map(&[("dt", 0.005), ("k", 0.02)])
    );
    assert_eq!(
        spec(&format!(
            r#"{{{base},"target":0.01,"targets":{{"k":0.05}}}}"#
        ))
        .unwrap(),
        map(&[("dr", 0.01), ("dt", 0.01), ("eta", 0.01), ("k", 0.05)])
    );
    assert_eq!(
        spec(&format!(
            r#"{{{base},"target":0.01,"quantities":["dt","eta"]}}"#
        ))
        .unwrap(),
        map(&[("dt", 0.01), ("eta", 0.01)])
    );
    for (json, field) in [
        (
            format!(r#"{{{base},"targets":{{"Dt":0.01}}}}"#),
            "targets.Dt",
        ),
        (
            format!(r#"{{{base},"targets":{{"dt":0.5}}}}"#),
            "targets.dt",
        ),
        (
            format!(r#"{{{base},"quantities":["dt"],"plan":[{{"n":8,"order":2,"configs":2}}]}}"#),
            "quantities",
        ),
        (
            format!(r#"{{{base},"targets":{{"dt":0.01}},"quantities":["dt","k"]}}"#),
            "target",
        ),
        (
            format!(r#"{{{base},"target":0.01,"targets":{{"k":0.01}},"quantities":["dt"]}}"#),
            "targets.k",
        ),
        (
            format!(r#"{{{base},"target":0.01,"quantities":["dt","dt"]}}"#),
            "quantities[1]",
        ),
        (
            format!(
                r#"{{{base},"targets":{{"dt":0.01}},"plan":[{{"n":8,"order":2,"configs":2}}]}}"#
            ),
            "plan",
        ),
    ] {
        let e = normalize(&req(&json)).unwrap_err();
        assert_eq!(Some(e.field.as_str()), Some(field), "{json}: {e}");
    }
    // Only the judged coefficients drive the rounds: a noisy K does not grow a Dt-only job.
    let dt_only = JobSpec {
        plan: pilot(),
        ..normalize(&req(&format!(r#"{{{base},"targets":{{"dt":0.01}}}}"#))).unwrap()
    };
    let levels = vec![
        (stats(16, 0.02), 1.6),
        (stats(4, 0.001), 4.0),
        (stats(4, 0.001), 4.0),
    ];
    let c = Coefficients {
        dt: estimate(1.0, 0.001, 0.001),
        dr: estimate(1.0, 0.5, 0.001),
        k: estimate(1.0, 0.5, 0.001),
        eta: Some(estimate(1.0, 0.5, 0.001)),
    };
    assert!(matches!(next_round(&dt_only, &c, &levels), Round::Stop(_)));
}

fn estimate(value: f64, stderr: f64, systematic: f64) -> Estimate {
    Estimate {
        value,
        stderr: Some(stderr),
        systematic: Some(systematic),
        finite_size: None,
        finite_size_residual: None,
        dof: None,
        total: None,
        target: None,
        met: None,
    }
}

/// Statistics of `n` configurations with standard deviation `sd`.
fn stats(n: u64, sd: f64) -> Partial {
    let w = csm_shared::service::Welford {
        count: n,
        mean: 1.0,
        m2: sd * sd * (n - 1) as f64,
    };
    Partial {
        dt: w,
        dr: w,
        k: w,
        eta: Some(w),
        dt_eta: None,
        k_eta: None,
        hq: None,
    }
}

/// The rounds: met targets stop; a missed one grows the levels by the multilevel rule
/// (the cheap, noisy base level far more than the costly, quiet difference levels), at
/// most eightfold a round and never past the cap; a systematic error above the target
/// stops with the reason.
#[test]
fn rounds_meet_the_target_at_least_cost() {
    let spec = JobSpec {
        plan: pilot(),
        ..normalize(&req(
            r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_configs":200}"#,
        ))
        .unwrap()
    };
    // Base: sd 0.02 per configuration at 0.1 s; differences: sd 0.001 at 1 s each.
    let levels = vec![
        (stats(16, 0.02), 1.6),
        (stats(4, 0.001), 4.0),
        (stats(4, 0.001), 4.0),
    ];
    let se = |m: f64| (0.0004 / m + 1e-6 / 4.0).sqrt();
    let c = |se: f64, sys: f64| Coefficients {
        dt: estimate(1.0, se, sys),
        dr: estimate(1.0, se, sys),
        k: estimate(1.0, se, sys),
        eta: Some(estimate(1.0, se, sys)),
    };
    // se 0.005 at M = 16: the target 0.01 is met.
    assert!(
        matches!(next_round(&spec, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("every coefficient"))
    );
    // A target of 0.002 needs M ~ 0.0004 / (0.002^2 - 0.001^2) ~ 133 base configurations.
    let tight = JobSpec {
        targets: COEFFICIENTS
            .iter()
            .map(|q| (q.to_string(), 0.002))
            .collect(),
        ..spec.clone()
    };
    match next_round(&tight, &c(se(16.0), 0.001), &levels) {
        Round::Grow { base, series } => {
            assert!((16 * 8 - 10..=16 * 8).contains(&base), "{base}");
            assert!((4..=8).contains(&series), "{series}");
        }
        r => panic!("{r:?}"),
    }
    // At the cap: stop, and say so.
    let capped = JobSpec {
        max_configs: Some(16),
        ..tight.clone()
    };
    assert!(
        matches!(next_round(&capped, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("cap of 16"))
    );
    // A systematic error above the target cannot be sampled away: the order series is
    // escalated one order, then, at the highest order, the job stops and says why.
    assert_eq!(
        next_round(&tight, &c(se(16.0), 0.003), &levels),
        Round::Escalate {
            order: 6,
            series: 4
        }
    );
    let mut escalated = tight.clone();
    escalated.plan.push(LevelSpec {
        order: 6,
        ..escalated.plan[2]
    });
    let mut levels6 = levels.clone();
    levels6.push((stats(4, 0.001), 12.0));
    assert!(
        matches!(next_round(&escalated, &c(se(16.0), 0.003), &levels6), Round::Stop(why) if why.contains("systematic") && why.contains("no escalation left"))
    );
    // When the finite-size residual is what exceeds the target, a higher order cannot help.
    let residual_bound = |e: Estimate| Estimate {
        finite_size_residual: Some(0.0025),
        ..e
    };
    let by_residual = Coefficients {
        dt: residual_bound(estimate(1.0, se(16.0), 0.003)),
        dr: residual_bound(estimate(1.0, se(16.0), 0.003)),
        k: residual_bound(estimate(1.0, se(16.0), 0.003)),
        eta: Some(residual_bound(estimate(1.0, se(16.0), 0.003))),
    };
    assert!(
        matches!(next_round(&tight, &by_residual, &levels), Round::Stop(why) if why.contains("finite-size residual"))
    );
    // A CPU cap cuts the round to what it leaves, then stops the job.
    let cpu_capped = JobSpec {
        max_cpu_seconds: Some(9.6 + 5.0),
        ..tight.clone()
    };
    match next_round(&cpu_capped, &c(se(16.0), 0.001), &levels) {
        // 5 CPU s left at 0.1 s per base configuration: at most 50 more.
        Round::Grow { base, .. } => assert!((17..=66).contains(&base), "{base}"),
        r => panic!("{r:?}"),
    }
    let spent = JobSpec {
        max_cpu_seconds: Some(9.6),
        ..tight.clone()
    };
    assert!(
        matches!(next_round(&spent, &c(se(16.0), 0.001), &levels), Round::Stop(why) if why.contains("CPU s"))
    );
    let (total, met) = judge(0.01, &estimate(0.4, 0.003, 0.004));
    assert!((total - 0.005).abs() < 1e-15 && !met);
    // An unknown systematic error never meets a target.
    let unknown = Estimate {
        systematic: None,
        ..estimate(1.0, 1e-4, 0.0)
    };
    assert!(!judge(0.01, &unknown).1);
}

/// A fixed pilot: N = 64, L = 3 with two-body on 16, L = 4, 5 on 4.
/// Without a CPU cap a round's counts follow from the merged values alone, not from the
/// solver seconds the batches took (which vary from run to run): the same seed gives the
/// same plan on any machine. A rebuilt node once stopped at 128 base configurations instead of
/// its 129 because the rule read the measured seconds.
#[test]
fn rounds_do_not_depend_on_the_measured_seconds() {
    let spec = JobSpec {
        plan: pilot(),
        targets: COEFFICIENTS
            .iter()
            .map(|q| (q.to_string(), 0.004))
            .collect(),
        ..normalize(&req(
            r#"{"gamma":0.9,"y":10,"phi":0.2,"target":0.01,"max_configs":1000}"#,
        ))
        .unwrap()
    };
    let se = (0.0004 / 16.0 + 1e-6 / 4.0_f64).sqrt();
    let c = Coefficients {
        dt: estimate(1.0, se, 0.001),
        dr: estimate(1.0, se, 0.001),
        k: estimate(1.0, se, 0.001),
        eta: Some(estimate(1.0, se, 0.001)),
    };
    let at = |base: f64, series: f64| {
        next_round(
            &spec,
            &c,
            &[
                (stats(16, 0.02), base),
                (stats(4, 0.001), series),
                (stats(4, 0.001), series),
            ],
        )
    };
    let round = at(1.6, 4.0);
    assert!(
        matches!(round, Round::Grow { base, .. } if base > 16 && base < 16 * 8),
        "{round:?}"
    );
    for (base, series) in [(1.7, 4.0), (1.6, 9.0), (16.0, 0.4), (0.01, 100.0)] {
        assert_eq!(at(base, series), round, "seconds {base}, {series}");
    }
}

fn pilot() -> Vec<LevelSpec> {
    levels_of(&Scheme {
        n: 64,
        base_order: 3,
        high_order: 5,
        base_configs: 16,
        series_configs: 4,
        two_body: true,
    })
}

#[test]
fn errors_name_the_field() {
    for (json, field) in [
        (r#"{"gamma":1.5,"y":1,"phi":0.1,"target":0.01}"#, "gamma"),
        (r#"{"gamma":0,"y":0,"phi":0.1,"target":0.01}"#, "y"),
        (r#"{"gamma":0.5,"y":1,"phi":0.7,"target":0.01}"#, "phi"),
        (r#"{"gamma":0.5,"y":1,"phi":0.1}"#, "target"),
        (r#"{"gamma":0.5,"y":1,"phi":0.1,"target":1e-9}"#, "target"),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2},{"n":100000,"order":2,"configs":2}]}"#,
            "plan[1].n",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":300,"order":8,"configs":2}]}"#,
            "plan[0].n",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":0,"configs":2}]}"#,
            "plan[0].order",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":0}]}"#,
            "plan[0].configs",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2,"reference_order":2}]}"#,
            "plan[0].reference_order",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":3,"configs":2,"reference_order":2}]}"#,
            "plan[0].reference_order",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2},{"n":8,"order":3,"configs":3,"reference_order":2}]}"#,
            "plan[1].configs",
        ),
        (
            r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[{"n":8,"order":2,"configs":2,"two_body":true},{"n":8,"order":3,"configs":2,"reference_order":2}]}"#,
            "plan[1].reference_order",
        ),
        (r#"{"gamma":0.5,"y":1,"phi":0.1,"plan":[]}"#, "plan"),
    ] {
        let err = normalize(&req(json)).unwrap_err();
        assert_eq!(Some(err.field.as_str()), Some(field), "{json}: {err}");
    }
}
