"""A client of the csm job service (standard library only).

The service computes short-time transport coefficients of suspensions of core-shell particles
(gamma = a/b, y = kappa b, volume fraction phi). ``Client.submit`` posts a job, ``wait``
follows it to a final status, ``result`` returns its result as plain dicts and ``rows`` a flat
row per coefficient. Every number is dimensionless, relative to the isolated particle
(``RELATIVE_TO``); the field meanings are in the repository's docs/api.md.
"""

import json
import math
import os
import time
import urllib.error
import urllib.parse
import urllib.request

__all__ = ["Client", "CsmError", "JobFailed", "FINAL", "RELATIVE_TO"]
__version__ = "0.1.0"

#: Statuses after which a job never changes.
FINAL = ("succeeded", "failed", "canceled")

#: What each coefficient is relative to.
RELATIVE_TO = {
    "dt": "Dt/D0t: D0t of the isolated core-shell particle",
    "dr": "Dr/D0r: D0r of the isolated core-shell particle",
    "k": "K = U/U0: the isolated particle's settling velocity",
    "eta": "eta_inf/eta0: the solvent viscosity",
}


class CsmError(Exception):
    """An error answer of the server: HTTP status, stable code, the field at fault."""

    def __init__(self, status, code, message, field=None):
        super().__init__(f"{status} {code}: {message}" + (f" (field {field})" if field else ""))
        self.status = status
        self.code = code
        self.message = message
        self.field = field


class JobFailed(Exception):
    """The job ended failed or canceled; ``job`` is its last view."""

    def __init__(self, job):
        super().__init__(f"job {job['id']} {job['status']}: {job.get('error')}")
        self.job = job


def _number(v):
    """JSON's "inf" (an impermeable shell, y = inf) as a float."""
    return math.inf if v == "inf" else v


def _wire(v):
    return "inf" if isinstance(v, float) and math.isinf(v) and v > 0 else v


def _numbers(estimate):
    """An atlas estimate with its y values (``"inf"`` on the wire) as floats."""
    estimate["y"] = _number(estimate["y"])
    for node in estimate["nodes"]:
        node["y"] = _number(node["y"])
    return estimate


class Client:
    """A csm server at ``url`` (default ``$CSM_SERVER`` or http://127.0.0.1:8080), with the
    client bearer ``token`` (default ``$CSM_CLIENT_TOKEN``; none on an open loopback server)."""

    def __init__(self, url=None, token=None, timeout=30.0):
        self.url = (url or os.environ.get("CSM_SERVER") or "http://127.0.0.1:8080").rstrip("/")
        self.token = token if token is not None else os.environ.get("CSM_CLIENT_TOKEN")
        self.timeout = timeout

    def _call(self, method, path, body=None, query=None):
        url = self.url + path
        if query:
            url += "?" + urllib.parse.urlencode(query)
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(url, data=data, method=method)
        req.add_header("accept", "application/json")
        if data is not None:
            req.add_header("content-type", "application/json")
        if self.token:
            req.add_header("authorization", f"Bearer {self.token}")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                text = resp.read().decode()
        except urllib.error.HTTPError as e:
            text = e.read().decode(errors="replace")
            try:
                err = json.loads(text)
            except ValueError:
                err = {"code": "http_error", "message": text or e.reason}
            raise CsmError(e.code, err.get("code"), err.get("message"), err.get("field")) from None
        return json.loads(text) if text else None

    def submit(self, gamma, y, phi, target=None, plan=None, seed=None, batch_size=None,
               targets=None, quantities=None, max_configs=None, hq_qmax=None, max_cpu_seconds=None,
               compute=None):
        """Posts a job; returns its id (an identical job already stored returns its id).
        ``quantities`` may include ``"H(q)"`` (the hydrodynamic function up to ``hq_qmax``,
        default 12; see ``hq_rows``). ``max_cpu_seconds`` caps a target job's solving time;
        the planner's choice and its alternatives are in ``job(id)["spec"]["planner"]``.
        A target job the atlas already meets succeeds at once from it (``result["source"]``
        is ``"atlas"``, no configuration); ``compute=True`` computes it anyway."""
        body = {"gamma": gamma, "y": _wire(float(y)), "phi": phi}
        for key, value in (("target", target), ("plan", plan), ("seed", seed), ("batch_size", batch_size),
                           ("targets", targets), ("quantities", quantities), ("max_configs", max_configs),
                           ("hq_qmax", hq_qmax), ("max_cpu_seconds", max_cpu_seconds), ("compute", compute)):
            if value is not None:
                body[key] = value
        return self._call("POST", "/v1/jobs", body)["id"]

    def job(self, job, si=None):
        """The job's whole view (status, progress, result, spec). ``si``: a dict with
        ``b_m`` (outer radius, m), ``eta0_pa_s`` (solvent viscosity) and ``temperature_k``
        adds ``view["si"]``: D0t, D0r, Dt and Dr in SI units."""
        return self._call("GET", f"/v1/jobs/{int(job)}", query=si)

    def jobs(self, status=None, limit=20):
        """The latest jobs, newest first; ``status`` a status or a list of them."""
        query = {"limit": limit}
        if status:
            query["status"] = status if isinstance(status, str) else ",".join(status)
        return self._call("GET", "/v1/jobs", query=query)

    def configs(self, job, level=0):
        """The stored per-configuration values of one level of the job's plan, in index order
        (``{"level", "spec", "configs": [{"index", "dt", "dr", "k", "eta", "nu", ...}]}``;
        on an order-difference level, the per-configuration differences)."""
        return self._call("GET", f"/v1/jobs/{int(job)}/configs", query={"level": int(level)})

    def workers(self):
        """The workers the server heard from in the last minute, and the batch each holds."""
        return self._call("GET", "/v1/workers")

    def cancel(self, job):
        return self._call("POST", f"/v1/jobs/{int(job)}/cancel", {})

    def single_particle(self, gamma, y):
        """The isolated particle: D0t and D0r relative to a hard sphere of radius b, [eta]."""
        return self._call("GET", "/v1/single-particle", query={"gamma": gamma, "y": _wire(float(y))})

    def estimate(self, gamma, y, phi, target=None):
        """The atlas's estimate, at once (no job): per coefficient ``value``, ``total`` error
        and its parts, the nodes used, and with ``target`` whether a job is needed. Beyond
        the atlas's densest nodes (``atlas.phi_max``) the answer is an extrapolation in phi
        (``extrapolated`` true, an ``extrapolation_error`` per coefficient): a preview, for
        which ``job_needed`` is true with any target. Beyond ``atlas.dense_from`` (when
        present) it reads nodes computed at the looser ``atlas.dense_node_targets``.

        Scalars give one estimate (a dict, the JSON of ``GET /v1/estimate``). Sequences (of
        equal length, or scalars broadcast against them) give a list of estimates in order,
        fetched 10 000 per request through ``POST /v1/estimates``, so that a fit over a series
        can call it thousands of times; ``y`` may be ``math.inf``."""
        columns = [gamma, y, phi]
        lengths = {len(c) for c in columns if isinstance(c, (list, tuple))}
        if not lengths:
            query = {"gamma": gamma, "y": _wire(float(y)), "phi": phi}
            if target is not None:
                query["target"] = target
            return _numbers(self._call("GET", "/v1/estimate", query=query))
        if len(lengths) > 1:
            raise ValueError(f"gamma, y and phi have different lengths {sorted(lengths)}")
        n = lengths.pop()
        columns = [list(c) if isinstance(c, (list, tuple)) else [c] * n for c in columns]
        points = [{"gamma": g, "y": _wire(float(yy)), "phi": p} for g, yy, p in zip(*columns)]
        out = []
        for start in range(0, len(points), 10_000):
            body = {"points": points[start:start + 10_000]}
            if target is not None:
                body["target"] = target
            out.extend(_numbers(e) for e in self._call("POST", "/v1/estimates", body)["estimates"])
        return out

    def wait(self, job, timeout=None, poll=1.0, progress=None):
        """Polls until the job is final; returns its view, raises ``JobFailed`` if it failed or
        was canceled and ``TimeoutError`` after ``timeout`` seconds. ``progress(view)`` is
        called after each poll."""
        start = time.monotonic()
        while True:
            view = self.job(job)
            if progress:
                progress(view)
            if view["status"] == "succeeded":
                return view
            if view["status"] in FINAL:
                raise JobFailed(view)
            if timeout is not None and time.monotonic() - start >= timeout:
                raise TimeoutError(f"job {job} still {view['status']} after {timeout} s")
            time.sleep(poll)

    def result(self, job):
        """The result of a finished job (``coefficients``, ``extrapolation``, ``levels``,
        ``provenance``); raises ``JobFailed`` unless it succeeded."""
        view = job if isinstance(job, dict) else self.job(job)
        if view["status"] != "succeeded":
            raise JobFailed(view)
        return view["result"]

    def hq_rows(self, job):
        """One flat dict per shell of wave vectors of a finished H(q) job: q (= |q| b), n2,
        count, and value, stderr and systematic of H, H_distinct, S and D/D0 (= H/S); H is
        relative to the isolated particle's D0t. The peak, Dc and the GSE ratio are in
        ``self.result(job)["hq"]``."""
        view = job if isinstance(job, dict) else self.job(job)
        hq = self.result(view).get("hq")
        if hq is None:
            raise ValueError(f"job {view['id']} has no H(q): submit it with quantities=[\"H(q)\"]")
        out = []
        for shell in hq["shells"]:
            row = {"job": view["id"], "q": shell["q"], "n2": shell["n2"], "count": shell["count"]}
            for name in ("h", "h_distinct", "s", "d_over_d0"):
                est = shell[name]
                row[name] = est["value"]
                row[name + "_stderr"] = est.get("stderr")
                row[name + "_systematic"] = est.get("systematic")
            out.append(row)
        return out

    def rows(self, job, si=None):
        """One flat dict per coefficient of a finished job: job, gamma, y, phi, quantity,
        value, stderr, systematic (None: unknown), finite_size (Dt, K), relative_to, and the
        result's warnings joined. With ``si`` (see ``job``) the Dt and Dr rows also carry
        ``si_value``, ``si_stderr``, ``si_systematic`` and ``si_unit``."""
        view = job if isinstance(job, dict) else self.job(job, si=si)
        result = self.result(view)
        spec = view["spec"]
        warnings = "; ".join(result["extrapolation"].get("warnings", []))
        out = []
        for quantity in ("dt", "dr", "k", "eta"):
            est = result["coefficients"].get(quantity)
            if est is None:
                continue
            out.append({
                "job": view["id"],
                "gamma": spec["gamma"],
                "y": _number(spec["y"]),
                "phi": spec["phi"],
                "quantity": quantity,
                "value": est["value"],
                "stderr": est.get("stderr"),
                "systematic": est.get("systematic"),
                "finite_size": est.get("finite_size"),
                "relative_to": RELATIVE_TO[quantity],
                "warnings": warnings,
            })
        if view.get("si"):
            units = {"dt": ("dt_m2_per_s", "m^2/s"), "dr": ("dr_per_s", "1/s")}
            for row in out:
                key, unit = units.get(row["quantity"], (None, None))
                est = view["si"].get(key) if key else None
                row.update({
                    "si_value": est["value"] if est else None,
                    "si_stderr": est.get("stderr") if est else None,
                    "si_systematic": est.get("systematic") if est else None,
                    "si_unit": unit,
                })
        return out
