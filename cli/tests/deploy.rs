//! The deployment, checked rather than assumed: `csm work --name` and `--max-idle` (and their
//! CSM_WORKER_NAME / CSM_MAX_IDLE), then `deploy/csm-workers.slurm` run by a stand-in for
//! Slurm's `sbatch` against a real `csm serve` on loopback with both tokens: the array tasks
//! lease and finish a small job (N = 8, L = 2) under names carrying their array index, each
//! task exits 0 through `--max-idle`, the script refuses to start without CSM_SERVER or
//! CSM_WORKER_TOKEN, and SIGTERM reaches the worker through the script's `exec` (exit 0; with
//! the fault hooks, a task holding a lease releases its batch first). docker-compose.yml is
//! checked by scripts/check_compose.py (run by .ci/run), not here.

use std::collections::BTreeSet;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{Proc, serve_env, small_job, until};
use csm_client::Client;
use csm_shared::service::{BatchView, JobStatus};

const CSM: &str = env!("CARGO_BIN_EXE_csm");
const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/csm-workers.slurm");
const CLIENT_TOKEN: &str = "client-secret";
const WORKER_TOKEN: &str = "worker-secret";
/// The array job id the stand-in sbatch gives (task k of the array gets job id 4242 + k).
const ARRAY_JOB: u32 = 4242;

/// A stand-in for Slurm's `sbatch`, enough for deploy/csm-workers.slurm: options as
/// `--opt=value`, from the script's `#SBATCH` lines (up to its first command) and then the
/// command line, which overrides them; `--array` as `A-B[:S]` and `A` items separated by
/// commas (a `%N` throttle ignored). Like Slurm it copies the script to a spool file and
/// executes it (by its `#!` line) once per array index with SLURM_JOB_ID, SLURM_ARRAY_JOB_ID,
/// SLURM_ARRAY_TASK_ID, SLURM_CPUS_PER_TASK, SLURM_JOB_NAME and SLURMD_NODENAME set, the rest
/// of the environment exported, output to `--output` (`%A`, `%a`, `%j` replaced). Unlike
/// Slurm it then waits for the tasks and writes each one's pid and exit status to
/// `$STUB_SLURM_DIR/task-INDEX.{pid,rc}`; each task is a process group of its own (as under
/// slurmstepd), so that the test can end whatever a task left running.
const SBATCH: &str = r#"#!/usr/bin/env bash
set -euo pipefail
set -f
declare -A o=([output]="slurm-%j.out" [job-name]="sbatch")
take() { local a=${1#--}; if [[ $1 == --*=* ]]; then o[${a%%=*}]=${a#*=}; fi; }
script=""
for a in "$@"; do if [[ $a != -* ]]; then script=$a; break; fi; done
[ -n "$script" ] || { echo "sbatch: no batch script given" >&2; exit 1; }
while IFS= read -r line; do
    case $line in
        '#SBATCH '*) for tok in ${line#'#SBATCH '}; do take "$tok"; done ;;
        '#'*|'') ;;
        *) break ;;
    esac
done < "$script"
for a in "$@"; do [[ $a == -* ]] || break; take "$a"; done
dir=${STUB_SLURM_DIR:?}
cp "$script" "$dir/spool-script"
chmod +x "$dir/spool-script"
indices=()
if [ -n "${o[array]:-}" ]; then
    IFS=, read -ra items <<< "${o[array]%%\%*}"
    for item in "${items[@]}"; do
        step=1
        if [[ $item == *:* ]]; then step=${item#*:}; item=${item%:*}; fi
        if [[ $item == *-* ]]; then
            for ((i = ${item%-*}; i <= ${item#*-}; i += step)); do indices+=("$i"); done
        else
            indices+=("$item")
        fi
    done
fi
job=4242
echo "Submitted batch job $job"
pids=()
k=0
for i in "${indices[@]}"; do
    k=$((k + 1))
    out=${o[output]//%A/$job}; out=${out//%a/$i}; out=${out//%j/$((job + k))}
    setsid env SLURM_JOB_ID=$((job + k)) SLURM_ARRAY_JOB_ID=$job SLURM_ARRAY_TASK_ID="$i" \
        SLURM_CPUS_PER_TASK="${o[cpus-per-task]:-1}" SLURM_JOB_NAME="${o[job-name]}" \
        SLURMD_NODENAME=stubnode "$dir/spool-script" > "$out" 2>&1 &
    pids+=($!)
    echo $! > "$dir/task-$i.pid"
done
for k in "${!indices[@]}"; do
    if wait "${pids[k]}"; then s=0; else s=$?; fi
    echo "$s" > "$dir/task-${indices[k]}.rc"
done
"#;

/// `csm serve` on a free loopback port with both tokens; returns it with its URL.
fn serve(db: &Path) -> (Proc, String) {
    serve_env(
        db,
        "127.0.0.1:0",
        2,
        &[
            ("CSM_CLIENT_TOKEN", CLIENT_TOKEN),
            ("CSM_WORKER_TOKEN", WORKER_TOKEN),
        ],
    )
}

fn batches(client: &Client, id: i64) -> Vec<BatchView> {
    let (_, text) = client
        .raw("GET", &format!("/v1/jobs/{id}/batches"), None)
        .unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Waits for `child` to exit, killing it after `timeout`; its output.
fn wait_output(mut child: Child, what: &str, timeout: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > timeout {
            let _ = child.kill();
            panic!("{what} still running after {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

/// `csm work ARGS` against `url` with the worker token, output captured, at log level info.
fn csm_work(url: &str, args: &[&str], env: &[(&str, &str)]) -> Child {
    let mut cmd = Command::new(CSM);
    cmd.args(["work", "--server", url, "--threads", "1"])
        .args(args)
        .env("CSM_WORKER_TOKEN", WORKER_TOKEN)
        .env_remove("CSM_WORKER_NAME")
        .env_remove("CSM_MAX_IDLE")
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.spawn().expect("csm work starts")
}

#[test]
fn max_idle_makes_a_worker_without_work_exit_0_and_say_why() {
    let dir = tempfile::tempdir().unwrap();
    let (_server, url) = serve(&dir.path().join("jobs.sqlite"));
    let start = Instant::now();
    let child = csm_work(&url, &["--max-idle", "1", "--name", "lab-desktop-7"], &[]);
    let out = wait_output(child, "csm work --max-idle 1", Duration::from_secs(30));
    let took = start.elapsed();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}\n{log}", out.status);
    assert!(
        log.contains("no work for 1 s: exiting (--max-idle)"),
        "the worker says why it stopped:\n{log}"
    );
    assert!(log.contains("lab-desktop-7"), "{log}");
    assert!(took >= Duration::from_secs(1), "exited after {took:?}");
    eprintln!("idle worker exited after {:.2} s", took.as_secs_f64());
    // CSM_WORKER_NAME and CSM_MAX_IDLE do the same; the server saw the name.
    let child = csm_work(
        &url,
        &[],
        &[("CSM_WORKER_NAME", "from-env"), ("CSM_MAX_IDLE", "1")],
    );
    let out = wait_output(
        child,
        "csm work with CSM_MAX_IDLE=1",
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{:?}", out.status);
    let client = Client::new(&url, Some(CLIENT_TOKEN.to_string()));
    let seen: BTreeSet<String> = client
        .workers()
        .unwrap()
        .workers
        .into_iter()
        .map(|w| w.worker)
        .collect();
    assert!(
        seen.contains("lab-desktop-7/0") && seen.contains("from-env/0"),
        "{seen:?}"
    );
}

#[test]
fn bad_name_and_max_idle_are_refused_with_a_message() {
    let long = "x".repeat(201);
    // (flags, environment, what the message must say)
    type Case<'a> = (&'a [&'a str], &'a [(&'a str, &'a str)], &'a str);
    let cases: [Case; 7] = [
        (&["--max-idle", "0"], &[], "1 to 604800"),
        (&["--max-idle", "604801"], &[], "1 to 604800"),
        (&["--max-idle", "soon"], &[], "\"soon\""),
        (&["--name", ""], &[], "1 to 200 bytes"),
        (&["--name", &long], &[], "1 to 200 bytes, got 201"),
        (&[], &[("CSM_MAX_IDLE", "-3")], "CSM_MAX_IDLE"),
        (&[], &[("CSM_WORKER_NAME", "a\tb")], "control characters"),
    ];
    // Refused before any connection: the server address is never dialled.
    for (args, env, message) in cases {
        let child = csm_work("http://127.0.0.1:9", args, env);
        let out = wait_output(child, "csm work with a bad flag", Duration::from_secs(20));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} {env:?} accepted");
        assert!(err.contains(message), "{args:?} {env:?}: {err}");
    }
}

/// A temporary Slurm: `bin/sbatch` on the PATH, the task files, and the tasks' folder. Kills
/// (SIGKILL) the process groups of its tasks when dropped (nothing is left if they exited).
struct StubSlurm {
    dir: tempfile::TempDir,
}

impl StubSlurm {
    fn new() -> StubSlurm {
        let dir = tempfile::tempdir().unwrap();
        for sub in ["bin", "spool", "run"] {
            std::fs::create_dir(dir.path().join(sub)).unwrap();
        }
        let sbatch = dir.path().join("bin/sbatch");
        std::fs::write(&sbatch, SBATCH).unwrap();
        std::fs::set_permissions(&sbatch, std::fs::Permissions::from_mode(0o755)).unwrap();
        StubSlurm { dir }
    }

    fn path(&self, sub: &str) -> PathBuf {
        self.dir.path().join(sub)
    }

    /// `sbatch ARGS deploy/csm-workers.slurm` with `env` (CSM_BIN the built binary).
    fn sbatch(&self, args: &[&str], env: &[(&str, &str)]) -> Child {
        let path = format!(
            "{}:{}",
            self.path("bin").display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let mut cmd = Command::new("sbatch");
        cmd.args(args)
            .arg(SCRIPT)
            .current_dir(self.path("run"))
            .env("PATH", path)
            .env("STUB_SLURM_DIR", self.path("spool"))
            .env("CSM_BIN", CSM)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .env_remove("CSM_WORKER_NAME")
            .env_remove("CSM_MAX_IDLE")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.spawn().expect("the stand-in sbatch starts")
    }

    fn task_file(&self, index: u32, ext: &str) -> Option<String> {
        std::fs::read_to_string(self.path(&format!("spool/task-{index}.{ext}")))
            .ok()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
    }

    /// The exit status the stub recorded for array task `index`.
    fn rc(&self, index: u32) -> i32 {
        self.task_file(index, "rc")
            .unwrap_or_else(|| panic!("no exit status for task {index}"))
            .parse()
            .unwrap()
    }

    /// The log of array task `index` (the script's `--output`).
    fn log(&self, index: u32) -> String {
        let path = self.path(&format!("run/csm-worker-{ARRAY_JOB}_{index}.log"));
        std::fs::read_to_string(&path).unwrap_or_default()
    }
}

impl Drop for StubSlurm {
    fn drop(&mut self) {
        let Ok(entries) = std::fs::read_dir(self.path("spool")) else {
            return;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !(name.starts_with("task-") && name.ends_with(".pid")) {
                continue;
            }
            if let Ok(pid) = std::fs::read_to_string(e.path()) {
                let group = format!("-{}", pid.trim());
                let _ = Command::new("kill")
                    .args(["-KILL", "--", &group])
                    .stderr(Stdio::null())
                    .status();
            }
        }
    }
}

fn sigterm(pid: &str) {
    let ok = Command::new("kill")
        .args(["-TERM", pid])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -TERM {pid}");
}

#[test]
fn a_slurm_array_finishes_a_job_and_its_tasks_exit_when_idle() {
    let slurm = StubSlurm::new();
    let (_server, url) = serve(&slurm.path("jobs.sqlite"));
    let client = Client::new(&url, Some(CLIENT_TOKEN.to_string()));
    let id = client.submit(&small_job(6, 5, 2)).unwrap().id;
    let start = Instant::now();
    // One core a task (overriding the script's 8), exiting 2 s after the queue empties.
    let sbatch = slurm.sbatch(
        &["--array=1-3", "--cpus-per-task=1"],
        &[
            ("CSM_SERVER", &url),
            ("CSM_WORKER_TOKEN", WORKER_TOKEN),
            ("CSM_MAX_IDLE", "2"),
        ],
    );
    let out = wait_output(sbatch, "the array", Duration::from_secs(120));
    eprintln!("array of 3 done in {:.2} s", start.elapsed().as_secs_f64());
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.contains(&format!("Submitted batch job {ARRAY_JOB}")),
        "{said}"
    );
    let job = client.job(id).unwrap();
    assert_eq!(job.status, JobStatus::Succeeded, "{:?}", job.error);
    // The server heard each task under its array name (a done batch shows the host that
    // posted it, so the lease names are checked here and in the tasks' logs).
    let expected: BTreeSet<String> = (1..=3)
        .map(|i| format!("slurm-{ARRAY_JOB}_{i}@stubnode/0"))
        .collect();
    let seen: BTreeSet<String> = client
        .workers()
        .unwrap()
        .workers
        .into_iter()
        .map(|w| w.worker)
        .collect();
    assert_eq!(seen, expected, "the workers the server heard from");
    let mut leased = BTreeSet::new();
    for i in 1..=3 {
        let log = slurm.log(i);
        assert_eq!(slurm.rc(i), 0, "task {i}:\n{log}");
        assert!(
            log.contains("no work for 2 s: exiting (--max-idle)"),
            "task {i}:\n{log}"
        );
        assert!(log.contains("threads=1"), "task {i}:\n{log}");
        assert!(
            log.contains(&format!("name=slurm-{ARRAY_JOB}_{i}@stubnode")),
            "task {i}:\n{log}"
        );
        leased.extend(leased_batches(&log));
    }
    // Every batch was leased by one of the array's tasks, and is done.
    for b in batches(&client, id) {
        assert_eq!(b.status, "done", "{b:?}");
        assert!(leased.contains(&b.id), "batch {} leased by no task", b.id);
    }
}

/// The ids of the batches a worker's log says it leased (`batch{batch_id=7 ...}: ... batch
/// leased`).
fn leased_batches(log: &str) -> Vec<i64> {
    log.lines()
        .filter(|l| l.contains("batch leased"))
        .filter_map(|l| {
            let rest = l.split("batch_id=").nth(1)?;
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits.parse().ok()
        })
        .collect()
}

#[test]
fn the_slurm_script_needs_the_server_and_the_worker_token() {
    for (missing, message) in [
        ("CSM_SERVER", "set CSM_SERVER to the server URL"),
        (
            "CSM_WORKER_TOKEN",
            "set CSM_WORKER_TOKEN to the worker token",
        ),
    ] {
        let mut cmd = Command::new("bash");
        cmd.arg(SCRIPT)
            .env("CSM_BIN", CSM)
            .env("CSM_SERVER", "http://127.0.0.1:9")
            .env("CSM_WORKER_TOKEN", WORKER_TOKEN)
            .env("CSM_MAX_IDLE", "1")
            .env_remove(missing)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let out = wait_output(cmd.spawn().unwrap(), "the script", Duration::from_secs(20));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "started without {missing}");
        assert!(err.contains(message), "without {missing}: {err}");
    }
    // A bad CSM_MAX_IDLE is csm's to refuse, with its message.
    let out = Command::new("bash")
        .arg(SCRIPT)
        .env("CSM_BIN", CSM)
        .env("CSM_SERVER", "http://127.0.0.1:9")
        .env("CSM_WORKER_TOKEN", WORKER_TOKEN)
        .env("CSM_MAX_IDLE", "0")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--max-idle"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn sigterm_reaches_a_slurm_task_and_it_exits_0() {
    let slurm = StubSlurm::new();
    let (_server, url) = serve(&slurm.path("jobs.sqlite"));
    let client = Client::new(&url, Some(CLIENT_TOKEN.to_string()));
    // No CSM_MAX_IDLE: the task would wait for work until its time limit.
    let sbatch = slurm.sbatch(
        &["--array=7", "--cpus-per-task=1"],
        &[("CSM_SERVER", &url), ("CSM_WORKER_TOKEN", WORKER_TOKEN)],
    );
    let name = format!("slurm-{ARRAY_JOB}_7@stubnode/0");
    until("the task to ask for work", Duration::from_secs(30), || {
        client
            .workers()
            .ok()
            .filter(|w| w.workers.iter().any(|w| w.worker == name))
    });
    let pid = slurm.task_file(7, "pid").expect("the task's pid");
    let start = Instant::now();
    sigterm(&pid);
    let out = wait_output(sbatch, "the array after SIGTERM", Duration::from_secs(20));
    eprintln!(
        "task exited {:.2} s after SIGTERM",
        start.elapsed().as_secs_f64()
    );
    assert!(out.status.success());
    let log = slurm.log(7);
    assert_eq!(slurm.rc(7), 0, "{log}");
    assert!(log.contains("stopped by a signal"), "{log}");
}

#[test]
#[cfg_attr(
    not(feature = "fault-hooks"),
    ignore = "needs the worker's fault hooks: --features fault-hooks"
)]
fn sigterm_makes_a_slurm_task_release_its_batch_and_exit_0() {
    let slurm = StubSlurm::new();
    let (_server, url) = serve(&slurm.path("jobs.sqlite"));
    let client = Client::new(&url, Some(CLIENT_TOKEN.to_string()));
    let id = client.submit(&small_job(2, 6, 2)).unwrap().id;
    // The worker's delay hook holds the lease (heartbeating) until the signal.
    let sbatch = slurm.sbatch(
        &["--array=3", "--cpus-per-task=1"],
        &[
            ("CSM_SERVER", &url),
            ("CSM_WORKER_TOKEN", WORKER_TOKEN),
            ("CSM_WORKER_DEBUG_DELAY_MS", "600000"),
        ],
    );
    let name = format!("slurm-{ARRAY_JOB}_3@stubnode/0");
    let held = until(
        "the task to lease the batch",
        Duration::from_secs(30),
        || {
            batches(&client, id)
                .into_iter()
                .find(|b| b.status == "leased" && b.worker.as_deref() == Some(name.as_str()))
        },
    );
    sigterm(&slurm.task_file(3, "pid").expect("the task's pid"));
    let out = wait_output(sbatch, "the array after SIGTERM", Duration::from_secs(20));
    assert!(out.status.success());
    let log = slurm.log(3);
    assert_eq!(slurm.rc(3), 0, "{log}");
    assert!(log.contains("released: 1"), "{log}");
    let after = batches(&client, id)
        .into_iter()
        .find(|b| b.id == held.id)
        .unwrap();
    assert_eq!(after.status, "pending", "released, not expired: {after:?}");
    assert_eq!(after.failures, 0, "{after:?}");
}
