#!/usr/bin/env python3
"""docker-compose.yml is a valid Compose file and wires the service as the README says (run by
.ci/run).

1. The schema: the file is checked against the Compose Specification's JSON schema (the
   compose-spec project's `schema/compose-spec.json`, which `docker compose` itself validates
   against) as vendored and kept up to date by check-jsonschema (PyPI `check-jsonschema`,
   `--builtin-schema vendor.compose-spec`). The schema is strict (no unknown keys outside
   `x-` extensions, typed values), and it knows `build.dockerfile_inline`; `${VAR:?message}`
   interpolation stands in string values, which the schema takes as they are. A copy with a
   misspelt key must be refused, so that a validator that checks nothing fails this script.
2. What the schema cannot say: the worker's `--server` names the server service and the port
   the server listens on inside its container; the server listens on all interfaces there
   (0.0.0.0), publishes that port on the host's loopback only, and keeps its store on the named
   volume; both tokens are required (`${CSM_CLIENT_TOKEN:?...}`, `${CSM_WORKER_TOKEN:?...}`)
   and the worker gets the same worker token; the worker runs the image the server's build
   makes and starts after it; both stop on SIGTERM (which makes a worker release its batch),
   the worker with a grace period of at least 30 s to finish its configuration; the commands
   are exec-form lists (so csm is the container's process and gets the signal). Each of these
   rules is also run on a copy broken for it, which it must refuse.
3. With `--csm PATH` (the built binary), every `--flag` of the two commands is one that
   `csm serve --help` / `csm work --help` lists.

Prints "compose: ..." lines and exits 0, or names each problem and exits 1. Needs
check-jsonschema (which brings jsonschema and ruamel.yaml):
`python3 -m pip install check-jsonschema`.
"""

import argparse
import copy
import importlib.metadata
import os
import re
import subprocess
import sys
import tempfile
from urllib.parse import urlsplit

from ruamel.yaml import YAML

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
COMPOSE = os.path.join(ROOT, "docker-compose.yml")
SCHEMA = "vendor.compose-spec"
REQUIRED = re.compile(r"^\$\{([A-Za-z_][A-Za-z0-9_]*):\?[^}]*\}$")


def schema_problems(path):
    """check-jsonschema's verdict on one file: None if valid, else its output."""
    r = subprocess.run(
        [sys.executable, "-m", "check_jsonschema", "--builtin-schema", SCHEMA, path],
        capture_output=True,
        text=True,
    )
    return None if r.returncode == 0 else (r.stdout + r.stderr).strip()


def environment(service):
    """A service's environment as a dict (the mapping or the KEY=VALUE list form)."""
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(e.split("=", 1) if "=" in e else (e, None) for e in env)
    return {k: (None if v is None else str(v)) for k, v in env.items()}


def flag(command, name):
    """The value after `name` in an exec-form command (or `name=value`), else None."""
    for i, arg in enumerate(command):
        if arg == name and i + 1 < len(command):
            return str(command[i + 1])
        if str(arg).startswith(name + "="):
            return str(arg)[len(name) + 1 :]
    return None


def seconds(duration):
    """A Compose duration (`60s`, `1m30s`, `1h`) in seconds, else None."""
    parts = re.findall(r"(\d+(?:\.\d+)?)(us|ms|s|m|h)", str(duration))
    if not parts or "".join(n + u for n, u in parts) != str(duration):
        return None
    scale = {"us": 1e-6, "ms": 1e-3, "s": 1, "m": 60, "h": 3600}
    return sum(float(n) * scale[u] for n, u in parts)


def semantic_problems(doc):
    """The list of ways `doc` (the parsed compose file) breaks the rules of point 2."""
    bad = []
    services = doc.get("services") or {}
    server, worker = services.get("server"), services.get("worker")
    if server is None or worker is None:
        return ["services `server` and `worker` are both needed"]
    scmd, wcmd = server.get("command"), worker.get("command")
    for name, cmd, sub in (("server", scmd, "serve"), ("worker", wcmd, "work")):
        if not isinstance(cmd, list) or [str(c) for c in cmd[:2]] != ["csm", sub]:
            bad.append(f"{name}: command must be the exec-form list [csm, {sub}, ...], got {cmd!r}")
    if bad:
        return bad
    listen = flag(scmd, "--listen") or "127.0.0.1:8080"
    host, _, port = listen.rpartition(":")
    if host not in ("0.0.0.0", "[::]"):
        bad.append(f"server: --listen {listen} is not reachable from the worker containers (use 0.0.0.0)")
    published = []
    for p in server.get("ports") or []:
        if isinstance(p, dict):
            published.append((str(p.get("host_ip", "")), str(p.get("target", ""))))
        else:
            fields = str(p).split(":")
            published.append((fields[0] if len(fields) == 3 else "", fields[-1].split("/")[0]))
    if not any(target == port for _, target in published):
        bad.append(f"server: no ports entry publishes the port it listens on ({port})")
    for ip, target in published:
        if ip != "127.0.0.1":
            bad.append(f"server: port {target} is published beyond the host's loopback ({ip or 'all interfaces'})")
    db = flag(scmd, "--db") or "csm.sqlite"
    mounts = [str(v).split(":")[:2] for v in server.get("volumes") or [] if not isinstance(v, dict)]
    if not any(
        len(m) == 2 and m[0] in (doc.get("volumes") or {}) and db.startswith(m[1].rstrip("/") + "/")
        for m in mounts
    ):
        bad.append(f"server: the store {db} is not on a named volume")
    url = urlsplit(flag(wcmd, "--server") or "")
    if url.scheme != "http" or url.hostname != "server" or str(url.port) != port:
        bad.append(
            f"worker: --server {flag(wcmd, '--server')!r} must be http://server:{port} "
            "(the server service and the port it listens on)"
        )
    senv, wenv = environment(server), environment(worker)
    for service, env, var in (
        ("server", senv, "CSM_CLIENT_TOKEN"),
        ("server", senv, "CSM_WORKER_TOKEN"),
        ("worker", wenv, "CSM_WORKER_TOKEN"),
    ):
        m = REQUIRED.match(env.get(var) or "")
        if not m or m.group(1) != var:
            bad.append(f"{service}: {var} must be required from the environment (${{{var}:?message}}), got {env.get(var)!r}")
    for name, service in (("server", server), ("worker", worker)):
        if service.get("stop_signal") != "SIGTERM":
            bad.append(f"{name}: stop_signal must be SIGTERM, got {service.get('stop_signal')!r}")
    grace = seconds(worker.get("stop_grace_period", "10s"))
    if grace is None or grace < 30:
        bad.append(f"worker: stop_grace_period {worker.get('stop_grace_period', '10s (the default)')} is under 30 s")
    if "build" not in server or not server.get("image") or worker.get("image") != server.get("image"):
        bad.append("worker: must run the image the server's build makes (same `image`, build on the server)")
    depends = worker.get("depends_on") or []
    if "server" not in depends:
        bad.append("worker: must depend on the server")
    return bad


def breakages(doc):
    """Copies of `doc`, each broken for one rule of point 2, with what breaks it."""
    def edit(what, f):
        d = copy.deepcopy(doc)
        f(d["services"])
        return what, d

    def set_flag(cmd, name, value):
        cmd[cmd.index(name) + 1] = value

    return [
        edit("a worker pointed at another port", lambda s: set_flag(s["worker"]["command"], "--server", "http://server:9090")),
        edit("a worker pointed at another host", lambda s: set_flag(s["worker"]["command"], "--server", "http://localhost:8080")),
        edit("a server on its container's loopback", lambda s: set_flag(s["server"]["command"], "--listen", "127.0.0.1:8080")),
        edit("an optional client token", lambda s: s["server"]["environment"].update(CSM_CLIENT_TOKEN="${CSM_CLIENT_TOKEN:-}")),
        edit("a worker without its token", lambda s: s["worker"]["environment"].pop("CSM_WORKER_TOKEN")),
        edit("a worker stopped by SIGKILL", lambda s: s["worker"].update(stop_signal="SIGKILL")),
        edit("a server without stop_signal", lambda s: s["server"].pop("stop_signal")),
        edit("a worker with 5 s to stop", lambda s: s["worker"].update(stop_grace_period="5s")),
        edit("a shell-form worker command", lambda s: s["worker"].update(command="csm work --server http://server:8080")),
        edit("a port published on all interfaces", lambda s: s["server"].update(ports=["8080:8080"])),
    ]


def flag_problems(doc, csm):
    """Every `--flag` of the two commands is listed by the binary's --help."""
    bad = []
    for name, sub in (("server", "serve"), ("worker", "work")):
        cmd = [str(c) for c in doc["services"][name]["command"]]
        helptext = subprocess.run([csm, sub, "--help"], capture_output=True, text=True, check=True).stdout
        for arg in cmd[2:]:
            if arg.startswith("--") and not re.search(re.escape(arg.split("=")[0]) + r"(?![\w-])", helptext):
                bad.append(f"{name}: `csm {sub} --help` has no {arg}")
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csm", help="the built csm binary: check the commands' flags against its --help")
    args = ap.parse_args()
    problems = []
    version = importlib.metadata.version("check-jsonschema")

    verdict = schema_problems(COMPOSE)
    if verdict:
        problems.append(f"docker-compose.yml does not follow the Compose Specification schema:\n{verdict}")
    with open(COMPOSE, encoding="utf-8") as f:
        text = f.read()
    with tempfile.TemporaryDirectory() as tmp:
        broken = os.path.join(tmp, "docker-compose.yml")
        with open(broken, "w", encoding="utf-8") as f:
            f.write(text.replace("stop_signal:", "stop_signall:", 1))
        if schema_problems(broken) is None:
            problems.append("the schema check passed a file with a misspelt key (stop_signall): it checks nothing")
    print(f"compose: docker-compose.yml valid against the compose-spec schema of check-jsonschema {version}")

    doc = YAML(typ="safe").load(text)
    found = semantic_problems(doc)
    problems += found
    for what, d in breakages(doc):
        if not semantic_problems(d):
            problems.append(f"the wiring checks passed {what}")
    if args.csm:
        problems += flag_problems(doc, args.csm)
    if problems:
        for p in problems:
            print(f"docker-compose.yml: {p}", file=sys.stderr)
        sys.exit(1)
    print(
        "compose: worker -> http://server:PORT as the server listens, both tokens required, "
        f"SIGTERM; {len(breakages(doc))} broken copies refused"
        + ("; every flag known to the binary" if args.csm else "")
    )


if __name__ == "__main__":
    main()
