//! The workers that computed a job, as `csm status ID` prints them.

use csm_shared::service::{BuildInfo, Provenance};

fn build(b: Option<&BuildInfo>) -> String {
    b.map_or_else(|| "(build not recorded)".to_string(), BuildInfo::describe)
}

/// The server's build and one line per worker: its host, build, merged batches and
/// configurations, solver seconds and the leases that did not end merged, by how they ended.
pub fn print(p: &Provenance) {
    println!("server build: {}", build(p.build.as_ref()));
    if p.workers.is_empty() {
        return;
    }
    println!(
        "workers ({}):\n  {:<32} {:<16} {:>7} {:>7} {:>9} {:>7}  build",
        p.workers.len(),
        "worker",
        "host",
        "batches",
        "configs",
        "solve s",
        "retries"
    );
    for w in &p.workers {
        let why: Vec<String> = [
            ("released", w.released),
            ("failed", w.failed),
            ("expired", w.expired),
            ("canceled", w.canceled),
            ("stale posts", w.stale_posts),
        ]
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(what, n)| format!("{n} {what}"))
        .collect();
        println!(
            "  {:<32} {:<16} {:>7} {:>7} {:>9.2} {:>7}  {}{}",
            w.worker,
            w.host.as_deref().unwrap_or("?"),
            w.batches,
            w.configurations,
            w.solve_seconds,
            w.retries,
            build(w.build.as_ref()),
            if why.is_empty() {
                String::new()
            } else {
                format!(" [{}]", why.join(", "))
            }
        );
    }
}
