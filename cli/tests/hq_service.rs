//! H(q) through the service: a job asking for "H(q)" runs on real `csm serve` and `csm work`
//! processes; the merged per-shell statistics equal the same configurations solved here, the
//! finished H(q) is the base mean plus the order difference plus the finite-size term c S(q)
//! exactly, and its self part H - H_distinct is the job's Dt to round-off.

use std::time::Duration;

mod common;
use common::{serve, until, work};
use csm_client::Client;
use csm_compute::LevelJob;
use csm_shared::service::{JobRequest, JobStatus, LevelSpec, Partial};

#[test]
fn h_of_q_jobs_merge_exactly_and_their_self_part_is_dt() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"), "127.0.0.1:0", 30);
    let client = Client::new(&url, None);
    let base = LevelSpec {
        n: 8,
        order: 2,
        configs: 4,
        two_body: true,
        reference_order: None,
    };
    let diff = LevelSpec {
        order: 3,
        configs: 2,
        reference_order: Some(2),
        ..base
    };
    let request = JobRequest {
        gamma: 0.9,
        y: 10.0,
        phi: 0.2,
        target: None,
        targets: None,
        quantities: Some(vec!["H(q)".to_string()]),
        max_configs: None,
        max_cpu_seconds: None,
        hq_qmax: Some(6.0),
        plan: Some(vec![base, diff]),
        seed: Some(5),
        batch_size: Some(2),
        compute: None,
    };
    let id = client.submit(&request).unwrap().id;
    let _a = work(&url, 0);
    let _b = work(&url, 0);
    let job = until("the job to finish", Duration::from_secs(120), || {
        client.job(id).ok().filter(|j| j.status.is_terminal())
    });
    assert_eq!(job.status, JobStatus::Succeeded, "{:?}", job.error);
    let s = &job.spec;
    assert_eq!(s.hq_qmax, Some(6.0));
    // The same configurations solved here, level by level.
    let direct: Vec<Partial> = s
        .plan
        .iter()
        .map(|level| {
            let lj = LevelJob::of_spec(s, *level);
            let configs: Vec<_> = (0..level.configs as u64)
                .map(|k| lj.solve_configuration(k, None).unwrap())
                .collect();
            for c in &configs {
                assert!(c.hq.as_ref().unwrap().check().is_ok());
            }
            Partial::of(&configs)
        })
        .collect();
    let hq = job.result.hq.as_ref().expect("H(q) of an H(q) job");
    let c = job.result.coefficients.as_ref().unwrap();
    assert_eq!(Some(hq.finite_size), c.dt.finite_size);
    let (b, d) = (
        direct[0].hq.as_ref().unwrap(),
        direct[1].hq.as_ref().unwrap(),
    );
    assert_eq!(hq.shells.len(), b.n2.len());
    assert!(hq.shells.len() > 10);
    for (i, shell) in hq.shells.iter().enumerate() {
        assert_eq!(shell.n2, b.n2[i]);
        let (s_mean, fs) = (b.s[i].mean, hq.finite_size);
        // One order step: no geometric tail, so the value is base + difference + c S.
        let want = b.h[i].mean + d.h[i].mean + fs * s_mean;
        assert!((shell.h.value - want).abs() < 1e-12, "n2 = {}", shell.n2);
        let want_d = b.h_distinct[i].mean + d.h_distinct[i].mean + fs * (s_mean - 1.0);
        assert!((shell.h_distinct.value - want_d).abs() < 1e-12);
        assert!((shell.s.value - s_mean).abs() < 1e-14);
        let self_part = shell.h.value - shell.h_distinct.value;
        assert!(
            (self_part - c.dt.value).abs() < 1e-12,
            "n2 = {}: H_self {self_part} against Dt {}",
            shell.n2,
            c.dt.value
        );
        assert!(shell.h.stderr.unwrap() > 0.0 && shell.h.systematic.is_some());
        assert!((shell.d_over_d0.value - shell.h.value / shell.s.value).abs() < 1e-12);
    }
    assert!(hq.dc.is_some() && hq.gse.is_some());
    // The configurations endpoint carries each configuration's H(q).
    let level0 = client.level_configs(id, 0).unwrap();
    assert!(level0.configs.iter().all(|c| c.hq.is_some()));
    // A job without "H(q)" has none, and hq_qmax alone is refused with the field named.
    let refused = client
        .raw(
            "POST",
            "/v1/jobs",
            Some(
                r#"{"gamma":0.9,"y":10,"phi":0.2,"hq_qmax":6,"plan":[{"n":8,"order":2,"configs":2}]}"#
                    .to_string(),
            ),
        )
        .unwrap_err();
    let text = format!("{refused:?}");
    assert!(text.contains("422") && text.contains("hq_qmax"), "{text}");
}
