"""The client against a real ``csm serve`` and ``csm work`` on loopback (``CSM_BIN``: the csm
binary; the Rust test cli/tests/python_client.rs runs this with the one cargo built)."""

import math
import os
import subprocess
import sys
import tempfile
import threading
import unittest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from csm_client import Client, CsmError, JobFailed  # noqa: E402
from csm_client.__main__ import main  # noqa: E402

CSM = os.environ.get("CSM_BIN")
PLAN = [{"n": 8, "order": 2, "configs": 4}]


@unittest.skipUnless(CSM, "CSM_BIN (the csm binary) not set")
class AgainstARealServer(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = tempfile.TemporaryDirectory()
        env = dict(os.environ, RUST_LOG="warn", NO_COLOR="1")
        cls.server = subprocess.Popen(
            [CSM, "serve", "--listen", "127.0.0.1:0", "--db", os.path.join(cls.dir.name, "jobs.sqlite")],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        found = threading.Event()
        cls.url = None

        def read():
            for line in cls.server.stderr:
                if "listening on " in line and cls.url is None:
                    cls.url = line.split("listening on ")[1].strip()
                    found.set()

        threading.Thread(target=read, daemon=True).start()
        if not found.wait(30):
            cls.server.kill()
            raise RuntimeError("csm serve did not say where it listens")
        cls.worker = subprocess.Popen([CSM, "work", "--server", cls.url, "--threads", "1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        cls.client = Client(cls.url)

    @classmethod
    def tearDownClass(cls):
        for p in (cls.worker, cls.server):
            p.kill()
            p.wait()
        cls.dir.cleanup()

    def test_submit_wait_and_rows(self):
        seen = []
        job = self.client.submit(gamma=0.9, y=10, phi=0.2, plan=PLAN, seed=3, batch_size=2)
        view = self.client.wait(job, timeout=120, poll=0.2, progress=lambda v: seen.append(v["status"]))
        self.assertEqual(view["status"], "succeeded")
        self.assertTrue(seen)
        rows = self.client.rows(job)
        print("\nrows of a tiny job (N = 8, L = 2, 4 configurations):")
        for r in rows:
            print(f"  {r['quantity']:>3} {r['value']:.5f} ± {r['stderr']:.5f}  finite-size {r['finite_size']}  ({r['relative_to']})")
        self.assertEqual([r["quantity"] for r in rows], ["dt", "dr", "k", "eta"])
        by = {r["quantity"]: r for r in rows}
        level = view["result"]["levels"][0]
        # Dr is the level's mean as it is; Dt is the mean plus its finite-size term.
        self.assertEqual(by["dr"]["value"], level["dr"]["mean"])
        self.assertAlmostEqual(by["dt"]["value"] - by["dt"]["finite_size"], level["dt"]["mean"], places=12)
        self.assertIsNone(by["dr"]["finite_size"])
        self.assertIsNone(by["dt"]["systematic"], "one level: no extrapolation in L, systematic unknown")
        self.assertIn("N = 8", by["dt"]["warnings"])
        self.assertTrue(all(0 < r["stderr"] < 0.1 for r in rows))
        # SI values: Dt = (Dt/D0t) D0t, D0t = kT/(6 pi eta0 b) (D0t/D0t_hs).
        si = {"b_m": 1e-7, "eta0_pa_s": 1e-3, "temperature_k": 298.15}
        si_rows = {r["quantity"]: r for r in self.client.rows(job, si=si)}
        d0t = 1.380649e-23 * 298.15 / (6 * math.pi * 1e-3 * 1e-7) * self.client.single_particle(0.9, 10)["d0t_ratio"]
        self.assertAlmostEqual(si_rows["dt"]["si_value"] / (by["dt"]["value"] * d0t), 1.0, places=12)
        self.assertEqual((si_rows["dt"]["si_unit"], si_rows["dr"]["si_unit"], si_rows["k"]["si_value"]), ("m^2/s", "1/s", None))
        with self.assertRaises(CsmError) as e:
            self.client.job(job, si={"b_m": 1e-7})
        self.assertEqual((e.exception.status, e.exception.field), (400, "eta0_pa_s"))
        # The per-configuration values average to the level's mean; the worker was seen.
        configs = self.client.configs(job)["configs"]
        self.assertEqual([c["index"] for c in configs], list(range(len(configs))))
        self.assertAlmostEqual(sum(c["dr"] for c in configs) / len(configs), level["dr"]["mean"], places=12)
        self.assertGreaterEqual(len(self.client.workers()["workers"]), 1)
        # The same request again is the same job.
        self.assertEqual(self.client.submit(gamma=0.9, y=10, phi=0.2, plan=PLAN, seed=3), job)

    def test_h_of_q(self):
        job = self.client.submit(gamma=1.0, y=math.inf, phi=0.3, plan=PLAN, seed=6,
                                 quantities=["H(q)"], hq_qmax=5)
        view = self.client.wait(job, timeout=120, poll=0.2)
        rows = self.client.hq_rows(view)
        self.assertGreater(len(rows), 5)
        dt = view["result"]["coefficients"]["dt"]["value"]
        for r in rows:
            self.assertLessEqual(r["q"], 5 + 1e-9)
            # The self part of H is Dt of the same job.
            self.assertAlmostEqual(r["h"] - r["h_distinct"], dt, places=12)
            self.assertAlmostEqual(r["d_over_d0"], r["h"] / r["s"], places=12)
        self.assertIn("dc", view["result"]["hq"])
        with self.assertRaises(ValueError):
            self.client.hq_rows(self.client.wait(self.client.submit(gamma=1.0, y=math.inf, phi=0.1, plan=PLAN, seed=4),
                                                 timeout=120, poll=0.2))

    def test_an_impermeable_shell_and_the_single_particle(self):
        hs = self.client.single_particle(1.0, math.inf)
        self.assertEqual((hs["d0t_ratio"], hs["d0r_ratio"], hs["intrinsic_viscosity"]), (1.0, 1.0, 2.5))
        job = self.client.submit(gamma=1.0, y=math.inf, phi=0.1, plan=PLAN, seed=4)
        rows = self.client.rows(self.client.wait(job, timeout=120, poll=0.2))
        self.assertEqual(rows[0]["y"], math.inf)

    def test_errors_name_the_field(self):
        with self.assertRaises(CsmError) as e:
            self.client.submit(gamma=2.0, y=10, phi=0.2, plan=PLAN)
        self.assertEqual((e.exception.status, e.exception.field), (422, "gamma"))
        with self.assertRaises(CsmError) as e:
            self.client.job(999999)
        self.assertEqual(e.exception.status, 404)
        job = self.client.submit(gamma=0.9, y=10, phi=0.3, plan=[{"n": 8, "order": 2, "configs": 100000}], seed=9)
        self.client.cancel(job)
        with self.assertRaises(JobFailed):
            self.client.wait(job, timeout=30, poll=0.2)

    def test_the_atlas(self):
        one = self.client.estimate(0.85, 15, 0.12, target=0.2)
        self.assertEqual(sorted(one["coefficients"]), ["dr", "dt", "eta", "k"])
        self.assertAlmostEqual(sum(n["weight"] for n in one["nodes"]), 1.0, places=12)
        self.assertFalse(one["job_needed"], "every coefficient of the atlas is within 20 % there")
        # Vectorized: the same answers, in order, with scalars broadcast and y = inf.
        phis = [0.02 + 0.005 * i for i in range(40)]
        many = self.client.estimate(0.85, [15] * 40, phis)
        self.assertEqual(len(many), 40)
        self.assertEqual(many[20], self.client.estimate(0.85, 15, phis[20]))
        hs = self.client.estimate([1.0, 0.3], math.inf, 0.1)
        self.assertEqual(hs[0]["y"], math.inf)
        self.assertEqual(hs[0]["coefficients"], hs[1]["coefficients"], "y = inf is the hard sphere for every gamma")
        with self.assertRaises(CsmError) as e:
            self.client.estimate(0.5, 1, 0.9)
        self.assertEqual((e.exception.status, e.exception.field), (422, "phi"))
        with self.assertRaises(CsmError) as e:
            self.client.estimate([0.5, 0.5], 1, [0.1, 0.9])
        self.assertEqual((e.exception.status, e.exception.field), (422, "points[1].phi"))
        with self.assertRaises(ValueError):
            self.client.estimate([0.5, 0.6], 1, [0.1, 0.2, 0.3])
        # A target the atlas meets is answered from it at once; compute=True computes.
        job = self.client.submit(gamma=0.85, y=15, phi=0.12, target=0.2, seed=11)
        view = self.client.job(job)
        self.assertEqual((view["status"], view["result"]["source"]), ("succeeded", "atlas"))
        self.assertEqual(view["progress"]["total"], 0)
        self.assertEqual(view["result"]["coefficients"]["dt"]["value"], one["coefficients"]["dt"]["value"])
        computed = self.client.submit(gamma=0.85, y=15, phi=0.12, target=0.2, seed=11, compute=True)
        self.assertNotEqual(computed, job)
        self.assertGreater(len(self.client.job(computed)["spec"]["plan"]), 0)
        self.client.cancel(computed)

    def test_the_command_line(self):
        job = self.client.submit(gamma=0.9, y=10, phi=0.2, plan=PLAN, seed=5)
        self.client.wait(job, timeout=120, poll=0.2)
        import contextlib
        import io
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            self.assertEqual(main(["--server", self.url, "rows", str(job)]), 0)
        lines = out.getvalue().splitlines()
        self.assertTrue(lines[0].startswith("job,gamma,y,phi,quantity,value"), lines[0])
        self.assertEqual(len(lines), 5)


if __name__ == "__main__":
    unittest.main()
