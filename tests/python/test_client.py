#!/usr/bin/python3
"""Tests of the demd Python client (client/python/demd) against a real demd: started here on
127.0.0.1 with free ports (read from DATA/demd.json), one worker of one thread, running the
real dem-worker on the shipped 2,500-sphere packing.

    /usr/bin/python3 tests/python/test_client.py [--build-dir DIR] [unittest options]

The binaries: $DEMD_BIN and $DEM_WORKER_BIN when set, else DIR/server/daemon/demd and
DIR/server/worker/dem-worker, DIR from --build-dir, else $BUILD_DIR, else build/ at the
repository root (two folders above this file). h5py (Debian's python3-h5py) checks the
series against result.h5.
"""
import builtins
import hashlib
import json
import math
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import unittest
import uuid
import zipfile
from unittest import mock

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent


def _build_dir_from_argv():
    for k, a in enumerate(sys.argv):
        if a == "--build-dir" and k + 1 < len(sys.argv):
            value = sys.argv[k + 1]
            del sys.argv[k:k + 2]
            return value
        if a.startswith("--build-dir="):
            del sys.argv[k]
            return a.split("=", 1)[1]
    return None


BUILD = pathlib.Path(_build_dir_from_argv() or os.environ.get("BUILD_DIR") or REPO / "build")
DEMD_BIN = os.environ.get("DEMD_BIN") or str(BUILD / "server" / "daemon" / "demd")
WORKER_BIN = os.environ.get("DEM_WORKER_BIN") or str(BUILD / "server" / "worker" / "dem-worker")
PACKAGE_DIR = REPO / "client" / "python"
if str(PACKAGE_DIR) not in sys.path:
    sys.path.insert(0, str(PACKAGE_DIR))

import demd  # noqa: E402
from demd import _http, _progress  # noqa: E402

SPEC = REPO / "examples" / "cylinder-2k" / "spec.json"
PACKING = REPO / "examples" / "cylinder-2k" / "cylinder-2k.txt"
SERIES_COLUMNS = ["time", "mean_height", "mean_height_normalised", "kinetic_energy",
                  "kinetic_energy_total", "kinetic_energy_translational",
                  "kinetic_energy_rotational", "max_velocity", "max_force", "mean_force",
                  "mean_displacement", "max_overlap", "wall_seconds", "stage"]
WAIT = 240  # seconds: a bound for any job here, far above what the 2k packing needs to rest

DAEMON = None
_RELAXED = None


def setUpModule():
    global DAEMON
    for path in (DEMD_BIN, WORKER_BIN):
        if not os.access(path, os.X_OK) and os.environ.get("DEMD_BIN"):
            raise RuntimeError("%s is not an executable (DEMD_BIN / DEM_WORKER_BIN)" % path)
        if not os.access(path, os.X_OK):
            raise unittest.SkipTest("%s is not built (set DEMD_BIN / DEM_WORKER_BIN or "
                                    "--build-dir)" % path)
    DAEMON = demd.LocalDaemon(demd_bin=DEMD_BIN, worker_bin=WORKER_BIN, workers=1,
                              threads_per_worker=1).start()


def tearDownModule():
    if DAEMON is not None:
        code = DAEMON.stop()
        if code not in (0, None):
            print("demd exited with status %s" % code, file=sys.stderr)


def client(**kwargs):
    return demd.Client(DAEMON.url, **kwargs)


def base_spec(name):
    """The 2k example as a dict, its packing named by an absolute path."""
    spec = json.loads(SPEC.read_text())
    spec["packing"] = {"path": str(PACKING)}
    spec["name"] = name
    return spec


def quick_spec(name):
    """One step of the 2k packing, no stop criterion: succeeds (max_steps) at once."""
    spec = base_spec(name)
    spec["run"]["max_steps"] = 1
    spec["run"]["stop"] = None
    return spec


def long_spec(name):
    """Runs until cancelled (no stop criterion, 1e8 steps)."""
    spec = base_spec(name)
    spec["run"]["max_steps"] = 100_000_000
    spec["run"]["stop"] = None
    return spec


def relaxed_job():
    """The 2k example, submitted from its spec file and waited for (once per run)."""
    global _RELAXED
    if _RELAXED is None:
        job = client().submit(SPEC)
        job.wait(timeout=WAIT, progress=False)
        _RELAXED = job
    return _RELAXED


def sha256_of(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


class TempDir:
    def setUp(self):
        super().setUp()
        self.tmp = pathlib.Path(tempfile.mkdtemp(prefix="demd-pytest-"))
        self.addCleanup(shutil.rmtree, self.tmp, True)


class Relax2k(TempDir, unittest.TestCase):
    """The 2k example to rest: state, series, analysis, files, result.h5, events."""

    @classmethod
    def setUpClass(cls):
        cls.job = relaxed_job()
        cls.h5_dir = pathlib.Path(tempfile.mkdtemp(prefix="demd-pytest-h5-"))
        cls.h5 = cls.job.result(cls.h5_dir)

    @classmethod
    def tearDownClass(cls):
        cls.h5.close()
        shutil.rmtree(cls.h5_dir, True)

    def test_succeeded_and_converged(self):
        job = self.job
        self.assertEqual(job.state, "succeeded", job.data)
        self.assertEqual(job.stop_reason, "converged")
        self.assertTrue(job.done)
        self.assertEqual(job.summary["spheres"], 2500)
        self.assertEqual(job.summary["input_name"], "cylinder-2k.txt")
        self.assertEqual(job.progress["step"], job.summary["steps"])
        again = client().job(job.id)
        self.assertEqual(again, job)
        self.assertEqual(again.summary, job.summary)

    def test_series_matches_result_h5(self):
        s = self.job.series()
        steps = self.h5["/series/step"][:]
        self.assertEqual(set(s), {"step"} | set(SERIES_COLUMNS))
        for name, column in s.items():
            self.assertEqual(len(column), len(steps), name)
        self.assertEqual(s["step"], [int(v) for v in steps])
        for name in SERIES_COLUMNS:
            if "/series/" + name not in self.h5:
                continue
            want = self.h5["/series/" + name][:]
            for a, b in zip(s[name], want):
                self.assertTrue(a == b or math.isclose(a, float(b), rel_tol=1e-12), name)
        self.assertEqual(s["step"][0], 0)
        self.assertEqual(s["step"][-1], self.job.summary["steps"])
        self.assertTrue(all(x < y for x, y in zip(s["step"], s["step"][1:])))
        self.assertEqual(set(s["stage"]), {0})

    def test_series_pages_since_and_fields(self):
        whole = self.job.series()
        n = len(whole["step"])
        self.assertEqual(self.job.series(page_size=97), whole)
        mid = whole["step"][n // 2]
        tail = self.job.series(since=mid)
        self.assertEqual(tail["step"], whole["step"][n // 2 + 1:])
        self.assertEqual(tail["time"], whole["time"][n // 2 + 1:])
        some = self.job.series(fields=["time", "kinetic_energy"], page_size=500)
        self.assertEqual(set(some), {"step", "time", "kinetic_energy"})
        self.assertEqual(some["kinetic_energy"], whole["kinetic_energy"])
        self.assertEqual(self.job.series(since=whole["step"][-1], fields="time"),
                         {"step": [], "time": []})
        with self.assertRaises(demd.Error) as e:
            self.job.series(fields=["no_such_column"])
        self.assertEqual(e.exception.code, "invalid_params")
        self.assertEqual(e.exception.http_status, 400)
        self.assertEqual(e.exception.details.get("field"), "fields")

    def test_analysis_mirrors_result_h5(self):
        a = self.job.analysis()
        for group, names in (("neighbours", ("r", "initial", "final")),
                             ("rdf", ("r", "initial", "final", "peaks")),
                             ("force_distribution", ("x", "p"))):
            for name in names:
                want = [float(v) for v in self.h5["/analysis/%s/%s" % (group, name)][:]]
                got = a[group][name]
                self.assertEqual(len(got), len(want), (group, name))
                for x, y in zip(got, want):
                    self.assertTrue(x == y or math.isclose(x, y, rel_tol=1e-12), (group, name))
        self.assertAlmostEqual(a["packing_fraction"]["final"],
                               float(self.h5["/analysis/packing_fraction/final"][()]), places=12)
        self.assertAlmostEqual(a["packing_fraction"]["final"],
                               self.job.summary["analysis"]["packing_fraction_final"], places=12)

    def test_fetch_checks_sha256(self):
        listing = {f["name"]: f for f in self.job.files()}
        self.assertIn("result.h5", listing)
        self.assertTrue({"name", "size", "modified_at", "sha256"} <= set(listing["result.h5"]))
        paths = self.job.fetch(self.tmp / "all")
        self.assertEqual([p.name for p in paths], list(listing))
        for p in paths:
            self.assertEqual(p.parent, self.tmp / "all")
            self.assertEqual(sha256_of(p), listing[p.name]["sha256"], p.name)
            self.assertEqual(p.stat().st_size, listing[p.name]["size"], p.name)
        self.assertEqual(sorted(os.listdir(self.tmp / "all")), sorted(listing))  # no .part
        summary = json.loads((self.tmp / "all" / "summary.json").read_text())
        self.assertEqual(summary["steps"], self.job.summary["steps"])
        one = self.job.fetch(self.tmp / "one", "summary.json")
        self.assertEqual(one, [self.tmp / "one" / "summary.json"])

    def test_fetch_refuses_a_checksum_mismatch(self):
        real = self.job.files()
        forged = [dict(f, sha256="0" * 64) for f in real]
        with mock.patch.object(demd.Job, "files", return_value=forged):
            with self.assertRaises(demd.Error) as e:
                self.job.fetch(self.tmp, ["summary.json"])
        self.assertEqual(e.exception.code, "checksum_mismatch")
        self.assertEqual(e.exception.details["file"], "summary.json")
        self.assertEqual(os.listdir(self.tmp), [])  # neither the file nor its .part

    def test_fetch_of_a_file_outside_the_list_is_bad_file(self):
        with self.assertRaises(demd.Error) as e:
            self.job.fetch(self.tmp, ["checkpoint.bin"])
        self.assertEqual(e.exception.code, "bad_file")
        self.assertEqual(e.exception.http_status, 400)

    def test_result_opens_result_h5_read_only(self):
        self.assertEqual(self.h5.mode, "r")
        self.assertEqual(self.h5["/particles/id"].shape, (2500,))
        stamp = (self.h5_dir / "result.h5").stat().st_mtime_ns
        with self.job.result(self.h5_dir) as again:  # the copy there is used as it is
            self.assertEqual(again["/series/step"].shape, self.h5["/series/step"].shape)
        self.assertEqual((self.h5_dir / "result.h5").stat().st_mtime_ns, stamp)

    def test_events_of_an_ended_job_end_at_once(self):
        events = list(self.job.events())
        self.assertEqual(events[-1].event, "end")
        self.assertEqual({e.event for e in events[:-1]} - {"series"}, set())
        name, data = events[-1]
        self.assertEqual(name, "end")
        self.assertEqual(data["state"], "succeeded")
        self.assertEqual(data["id"], self.job.id)

    def test_wait_on_an_ended_job_returns_at_once(self):
        start = time.monotonic()
        self.assertIs(self.job.wait(timeout=10), self.job)
        self.assertLess(time.monotonic() - start, 5)

    def test_cancel_of_a_succeeded_job_is_a_conflict(self):
        job = client().job(self.job.id)
        with self.assertRaises(demd.Error) as e:
            job.cancel()
        self.assertEqual(e.exception.code, "conflict")
        self.assertEqual(e.exception.http_status, 409)
        self.assertEqual(e.exception.details.get("state"), "succeeded")


class Errors(TempDir, unittest.TestCase):
    def test_bad_spec_is_422_with_its_field(self):
        with self.assertRaises(demd.Error) as e:
            client().submit({"name": "no-packing"})
        self.assertEqual(e.exception.code, "bad_spec")
        self.assertEqual(e.exception.http_status, 422)
        self.assertEqual(e.exception.details.get("field"), "packing")
        with self.assertRaises(demd.Error) as e:
            client().submit(dict(quick_spec("x"), name="a name with spaces"))
        self.assertEqual((e.exception.code, e.exception.details.get("field")), ("bad_spec", "name"))
        spec = quick_spec("bad-kn")
        spec["model"]["kn"] = -1
        with self.assertRaises(demd.Error) as e:
            client().submit(spec)
        self.assertEqual((e.exception.code, e.exception.http_status), ("bad_spec", 422))
        self.assertEqual(e.exception.details.get("field"), "model.kn")
        self.assertIn("model.kn", str(e.exception))

    def test_a_spec_file_that_is_not_json_is_bad_spec_here(self):
        path = self.tmp / "spec.json"
        path.write_text("{not json")
        with self.assertRaises(demd.Error) as e:
            client().submit(path)
        self.assertEqual(e.exception.code, "bad_spec")
        self.assertIsNone(e.exception.http_status)

    def test_unknown_job_and_sweep_are_404_not_found(self):
        with self.assertRaises(demd.Error) as e:
            client().job("0000000000000000")
        self.assertEqual((e.exception.code, e.exception.http_status), ("not_found", 404))
        self.assertEqual(e.exception.details.get("id"), "0000000000000000")
        self.assertTrue(e.exception.message)
        with self.assertRaises(demd.Error) as e:
            client().get_sweep("sw-0000000000000000")
        self.assertEqual((e.exception.code, e.exception.http_status), ("not_found", 404))

    def test_a_closed_port_is_a_connection_error_naming_the_url(self):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        url = "http://127.0.0.1:%d" % port
        c = demd.Client(url)
        for call in (c.health, lambda: c.job("0123456789abcdef"),
                     lambda: c.submit(quick_spec("nowhere"))):
            with self.assertRaises(demd.ConnectionError) as e:
                call()
            self.assertIsInstance(e.exception, demd.Error)
            self.assertIsInstance(e.exception, builtins.ConnectionError)
            self.assertEqual(e.exception.code, "connection")
            self.assertIsNone(e.exception.http_status)
            self.assertEqual(e.exception.url, url)
            self.assertIn(url, str(e.exception))

    def test_url_and_defaults(self):
        with mock.patch.dict(os.environ, {"DEMD_URL": DAEMON.url}):
            self.assertEqual(demd.Client().url, DAEMON.url)
            self.assertEqual(demd.Client().health()["status"], "ok")
        with mock.patch.dict(os.environ, {}, clear=True):
            self.assertEqual(demd.Client().url, "http://127.0.0.1:8741")
        host_port = DAEMON.url[len("http://"):]
        self.assertEqual(demd.Client(host_port).url, DAEMON.url)
        self.assertEqual(demd.Client(DAEMON.url + "/").url, DAEMON.url)


class Jobs(TempDir, unittest.TestCase):
    def test_submit_uploads_the_packing_named_relative_to_the_spec(self):
        folder = self.tmp / "specs" / "here"
        folder.mkdir(parents=True)
        (self.tmp / "packings").mkdir()
        # A text of its own (a comment added), so that the upload's name is this file's.
        mine = self.tmp / "packings" / "my-2k.txt"
        mine.write_text("# %s\n" % uuid.uuid4().hex + PACKING.read_text())
        spec = quick_spec("relative-packing")
        spec["packing"] = {"path": "../../packings/my-2k.txt"}
        (folder / "spec.json").write_text(json.dumps(spec))
        cwd = os.getcwd()
        os.chdir(tempfile.gettempdir())  # not the spec's folder
        try:
            job = client().submit(str(folder / "spec.json"))
        finally:
            os.chdir(cwd)
        job.wait(timeout=WAIT, progress=False)
        self.assertEqual(job.state, "succeeded", job.data)
        self.assertEqual(job.summary["input_name"], "my-2k.txt")
        self.assertEqual(job.summary["input_sha256"], sha256_of(mine))
        # The spec demd ran names the upload (in DIR/inputs), not the client's file.
        ran = json.loads(job.fetch(self.tmp / "ran", ["spec.json"])[0].read_text())
        self.assertIn("inputs", ran["packing"]["path"])

    def test_packing_argument_replaces_the_specs_packing(self):
        spec = quick_spec("packing-argument")
        spec["packing"] = {"path": "/nonexistent/packing.txt"}
        job = client().submit(spec, packing=PACKING, priority=3)
        self.assertEqual(job.priority, 3)
        job.wait(timeout=WAIT, progress=False)
        self.assertEqual(job.state, "succeeded", job.data)
        self.assertEqual(job.summary["input_name"], "cylinder-2k.txt")

    def test_upload_answers_the_input(self):
        answer = client().upload(PACKING)
        self.assertEqual(answer["spheres"], 2500)
        self.assertEqual(answer["name"], "cylinder-2k.txt")
        self.assertEqual(answer["sha256"], sha256_of(PACKING))
        self.assertTrue(answer["id"].startswith("in-"))
        with self.assertRaises(demd.Error) as e:
            client().upload(text="1 2\n", name="broken.txt")
        self.assertEqual(e.exception.code, "bad_packing")
        self.assertEqual(e.exception.http_status, 422)

    def test_an_idempotency_key_gives_the_same_job(self):
        key = "pytest-" + uuid.uuid4().hex
        first = client().submit(quick_spec("idempotent"), idempotency_key=key)
        again = client().submit(quick_spec("idempotent"), idempotency_key=key)
        self.assertEqual(again.id, first.id)
        with self.assertRaises(demd.Error) as e:
            client().submit(quick_spec("idempotent"), priority=5, idempotency_key=key)
        self.assertEqual((e.exception.code, e.exception.http_status), ("conflict", 409))
        other = client().submit(quick_spec("idempotent"))  # a fresh random key
        self.assertNotEqual(other.id, first.id)
        for job in (first, other):
            job.wait(timeout=WAIT, progress=False)

    def test_submit_retries_once_with_the_same_key_after_a_lost_connection(self):
        real = _http.Transport.json
        calls = []

        def flaky(transport, method, path, query=None, body=None, headers=None, timeout=None):
            if method == "POST" and path == "/v1/jobs":
                calls.append(body["idempotency_key"])
                if len(calls) == 1:  # stored, but the answer is lost
                    real(transport, method, path, query, body, headers, timeout)
                    raise demd.ConnectionError("lost", url=transport.url)
            return real(transport, method, path, query, body, headers, timeout)

        with mock.patch.object(_http.Transport, "json", flaky):
            job = client().submit(quick_spec("retried"))
        self.assertEqual(len(calls), 2)
        self.assertEqual(calls[0], calls[1])
        named = client().jobs(name="retried")
        self.assertEqual([j.id for j in named], [job.id])
        job.wait(timeout=WAIT, progress=False)

    def test_jobs_follows_the_pages(self):
        prefix = "pages-%s-" % uuid.uuid4().hex[:8]
        made = [client().submit(quick_spec(prefix + str(k))) for k in range(3)]
        newest_first = [j.id for j in reversed(made)]
        self.assertEqual([j.id for j in client().jobs(name=prefix)], newest_first)
        self.assertEqual([j.id for j in client().jobs(name=prefix, page_size=1)], newest_first)
        self.assertEqual([j.id for j in client().jobs(name=prefix, limit=2, page_size=1)],
                         newest_first[:2])
        self.assertEqual(len(client().jobs(limit=1)), 1)
        for job in made:
            job.wait(timeout=WAIT, progress=False)
        done = client().jobs(state="succeeded", name=prefix)
        self.assertEqual(sorted(j.id for j in done), sorted(newest_first))
        self.assertTrue(all(isinstance(j, demd.Job) and j.state == "succeeded" for j in done))
        self.assertEqual(made[0].delete()["deleted"], True)
        with self.assertRaises(demd.Error) as e:
            made[0].refresh()
        self.assertEqual(e.exception.code, "not_found")

    def test_the_events_of_a_run_carry_every_sample_once(self):
        job = client().submit(SPEC)
        names, steps = [], []
        for name, data in job.events():
            names.append(name)
            if name == "series":
                steps += data["step"]
        self.assertEqual(names[-1], "end")
        self.assertEqual(job.state, "succeeded")
        self.assertIn("progress", names)
        self.assertEqual(steps, job.series(fields=["time"])["step"])

    def test_a_long_job_live_series_events_timeout_and_cancel(self):
        job = client().submit(long_spec("long"))
        self.addCleanup(lambda: job.refresh().done or job.cancel())
        start = time.monotonic()
        with self.assertRaises(demd.Timeout) as e:
            job.wait(timeout=1.5, progress=False)
        self.assertIsInstance(e.exception, demd.Error)
        self.assertIsInstance(e.exception, builtins.TimeoutError)
        self.assertEqual(e.exception.code, "timeout")
        self.assertLess(time.monotonic() - start, 15)
        self.assertFalse(job.done)

        seen, series_events, live = [], [], None
        running_since = time.monotonic()
        for event in job.events():
            seen.append(event.event)
            if event.event == "series":
                series_events.append(event.data)
            # Cancel once it has run a while (and sent series events, or 30 s went by).
            if live is None and seen.count("progress") >= 3 and (
                    series_events or time.monotonic() - running_since > 30):
                live = job.series()
                with self.assertRaises(demd.Error) as e:
                    job.analysis()
                self.assertEqual((e.exception.code, e.exception.http_status),
                                 ("not_found", 404))
                self.assertEqual(e.exception.details.get("state"), "running")
                self.assertIs(job.cancel(), job)
            if len(seen) > 100000:
                self.fail("no end after %d events" % len(seen))
        self.assertEqual(seen[-1], "end")
        self.assertEqual(seen.count("end"), 1)
        self.assertIn("progress", seen)
        self.assertEqual(job.state, "cancelled")
        self.assertEqual(job.refresh().state, "cancelled")
        self.assertEqual(job.stop_reason, "cancelled")

        # The series while it ran: the samples so far, in step order, columns of one length.
        self.assertIsNotNone(live)
        self.assertGreater(len(live["step"]), 1)
        self.assertTrue(all(x < y for x, y in zip(live["step"], live["step"][1:])))
        for name in SERIES_COLUMNS:
            self.assertEqual(len(live[name]), len(live["step"]), name)
        # Each series event: new samples as columns, in order, after the ones before.
        self.assertTrue(series_events, "no series event in %s" % sorted(set(seen)))
        last = -1
        for data in series_events:
            steps = data["step"]
            self.assertTrue(steps)
            self.assertGreater(steps[0], last)
            self.assertTrue(all(x < y for x, y in zip(steps, steps[1:])))
            for name, column in data.items():
                if isinstance(column, list):
                    self.assertEqual(len(column), len(steps), name)
            last = steps[-1]
        # After the end: result.h5's series, a superset of what was seen live.
        final = job.series(fields=["time"])
        self.assertEqual(final["step"][:len(live["step"])], live["step"])
        with job.result(self.tmp) as f:
            self.assertEqual(len(f["/series/step"]), len(final["step"]))
        self.assertIs(job.cancel(), job)  # again: it is cancelled already
        self.assertEqual(job.state, "cancelled")


class Sweeps(TempDir, unittest.TestCase):
    def test_a_sweep_of_two_points(self):
        c = client()
        sw = c.sweep(SPEC, {"model.mu": [0.4, 0.5]}, name="pytest-mu")
        self.assertIsInstance(sw, demd.Sweep)
        self.assertTrue(sw.id.startswith("sw-"))
        self.assertEqual(sw.size, 2)
        self.assertEqual(sw.mode, "product")
        self.assertIs(sw.wait(timeout=2 * WAIT, progress=False), sw)
        self.assertEqual(sw.state, "succeeded", sw.data)
        self.assertEqual(sw.counts["succeeded"], 2)
        jobs = sw.jobs()
        self.assertEqual([j.parameters for j in jobs], [{"model.mu": 0.4}, {"model.mu": 0.5}])
        self.assertTrue(all(j.state == "succeeded" and j.sweep_id == sw.id for j in jobs))
        self.assertEqual(jobs[0].name, "pytest-mu [model.mu=0.4]")
        self.assertEqual(jobs[0].summary["input_name"], "cylinder-2k.txt")
        rows = sw.table()
        self.assertEqual(len(rows), 2)
        self.assertEqual([r["model.mu"] for r in rows], [0.4, 0.5])
        self.assertEqual([r["id"] for r in rows], [j.id for j in jobs])
        for row, job in zip(rows, jobs):
            self.assertEqual(row["state"], "succeeded")
            self.assertEqual(row["steps"], job.summary["steps"])
            self.assertEqual(row["stop_reason"], "converged")
            self.assertAlmostEqual(row["packing_fraction"],
                                   job.summary["analysis"]["packing_fraction_final"], places=6)
        raw = sw.table(raw=True)
        self.assertEqual(raw[0]["model.mu"], "0.4")
        self.assertTrue(sw.table_csv().startswith("model.mu,id,state,"))
        self.assertEqual(c.get_sweep(sw.id).state, "succeeded")
        self.assertIn(sw.id, [s.id for s in c.sweeps()])
        self.assertIs(sw.cancel(), sw)  # an ended sweep: answered as it is
        self.assertEqual(sw.state, "succeeded")
        self.assertEqual(sw.delete()["deleted"], True)

    def test_a_zip_of_unequal_lists_is_invalid_params(self):
        with self.assertRaises(demd.Error) as e:
            client().sweep(quick_spec("zip"), {"model.mu": [0.3, 0.5], "model.kn": [1e5]},
                           mode="zip")
        self.assertEqual((e.exception.code, e.exception.http_status), ("invalid_params", 400))

    def test_cancel_of_a_sweep(self):
        sw = client().sweep(long_spec("long-sweep"), {"model.mu": [0.3, 0.5]})
        sw.cancel()
        sw.wait(timeout=WAIT, progress=False)
        self.assertEqual(sw.state, "cancelled", sw.data)
        self.assertEqual(sw.counts["cancelled"], 2)


class Token(TempDir, unittest.TestCase):
    """A demd that requires a token."""

    def setUp(self):
        super().setUp()
        self.token = uuid.uuid4().hex
        self.token_file = self.tmp / "token"
        self.token_file.write_text(self.token + "\n")
        self.token_file.chmod(0o600)
        self.daemon = demd.LocalDaemon(demd_bin=DEMD_BIN, worker_bin=WORKER_BIN,
                                       token_file=self.token_file).start()
        self.addCleanup(self.daemon.stop)
        env = {k: v for k, v in os.environ.items() if k not in ("DEM_TOKEN", "DEM_TOKEN_FILE")}
        patcher = mock.patch.dict(os.environ, env, clear=True)
        patcher.start()
        self.addCleanup(patcher.stop)

    def test_a_token_is_required(self):
        for c in (demd.Client(self.daemon.url), demd.Client(self.daemon.url, token="x" * 32)):
            self.assertEqual(c.health()["status"], "ok")  # health needs none
            for call in (c.jobs, lambda: c.job("0123456789abcdef"),
                         lambda: c.submit(quick_spec("no-token")),
                         lambda: list(demd.Job(c, {"id": "0123456789abcdef"}).events())):
                with self.assertRaises(demd.Error) as e:
                    call()
                self.assertEqual((e.exception.code, e.exception.http_status),
                                 ("unauthorized", 401))

    def test_the_token_from_the_argument_a_file_or_the_environment(self):
        self.assertEqual(demd.Client(self.daemon.url, token=self.token).jobs(), [])
        self.assertEqual(demd.Client(self.daemon.url, token_file=self.token_file).jobs(), [])
        with mock.patch.dict(os.environ, {"DEM_TOKEN": self.token}):
            job = demd.Client(self.daemon.url).submit(quick_spec("token-from-env"))
            job.wait(timeout=WAIT, progress=False)
            self.assertEqual(job.state, "succeeded")
        with mock.patch.dict(os.environ, {"DEM_TOKEN_FILE": str(self.token_file)}):
            self.assertEqual(len(demd.Client(self.daemon.url).jobs()), 1)

    def test_the_token_file_is_read_as_dem_client_reads_it(self):
        f = self.tmp / "t2"
        f.write_text("%s \r\n\n" % self.token)
        self.assertEqual(demd.read_token_file(f), self.token)


class Pieces(unittest.TestCase):
    """The client's own pieces, without demd."""

    def test_progress_line_is_dem_clients(self):
        line = _progress.progress_line({"id": "3f2a9c01d4e5b678", "state": "running", "progress": {
            "fraction": 0.5, "step": 12000, "kinetic_energy": 1.2e-7,
            "mean_height_normalised": 0.99912, "eta_seconds": 83}})
        self.assertEqual(line, "3f2a9c01d4e5b678 running [############............]  50.0%  "
                               "step 12000  E/N 1.200e-07  h/h0 0.99912  ETA 1m23s")
        self.assertEqual(_progress.progress_line({"id": "a", "state": "queued",
                                                  "progress": None}), "a queued")

    def test_server_sent_events_are_parsed(self):
        class Stream:
            def __init__(self, text):
                self.lines = [ln.encode() for ln in text.splitlines(True)]

            def readline(self):
                return self.lines.pop(0) if self.lines else b""

        text = (": keep-alive\n\nid: 1\nevent: state\ndata: {\"a\": 1}\n\n"
                "id: 2\r\nevent: series\r\ndata: {\"step\":\r\ndata: [1]}\r\n\r\n"
                "data: x\n\n")
        self.assertEqual(list(_http.read_events(Stream(text))),
                         [("state", '{"a": 1}', "1"), ("series", '{"step":\n[1]}', "2"),
                          ("message", "x", "2")])

    def test_event_is_a_pair_with_an_id(self):
        e = demd.Event("end", {"state": "succeeded"}, "7")
        name, data = e
        self.assertEqual((name, data, e.event, e.data, e.id),
                         ("end", {"state": "succeeded"}, "end", {"state": "succeeded"}, "7"))

    def test_error_strings(self):
        e = demd.Error("no job 'x'", code="not_found", http_status=404, details={"id": "x"})
        self.assertEqual(str(e), "not_found: no job 'x' (HTTP 404)")
        self.assertEqual(e.details, {"id": "x"})
        answer = _http.error_from_answer(502, b"<html>bad gateway</html>", "http://h/v1/x")
        self.assertEqual((answer.code, answer.http_status), ("http_502", 502))


class Packaging(TempDir, unittest.TestCase):
    def test_the_wheel_records_its_files(self):
        sys.path.insert(0, str(PACKAGE_DIR / "_build"))
        try:
            import demd_build
        finally:
            sys.path.remove(str(PACKAGE_DIR / "_build"))
        name = demd_build.build_wheel(str(self.tmp))
        self.assertEqual(name, "demd-%s-py3-none-any.whl" % demd.__version__)
        import base64
        with zipfile.ZipFile(self.tmp / name) as z:
            names = set(z.namelist())
            self.assertIn("demd/__init__.py", names)
            record = z.read("demd-%s.dist-info/RECORD" % demd.__version__).decode()
            rows = [line.split(",") for line in record.splitlines()]
            self.assertEqual({r[0] for r in rows}, names)
            for path, digest, size in rows:
                if path.endswith("RECORD"):
                    self.assertEqual((digest, size), ("", ""))
                    continue
                data = z.read(path)
                want = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
                self.assertEqual(digest, "sha256=" + want.decode(), path)
                self.assertEqual(int(size), len(data), path)
            metadata = z.read("demd-%s.dist-info/METADATA" % demd.__version__).decode()
            self.assertIn("Name: demd\n", metadata)
        sdist = demd_build.build_sdist(str(self.tmp))
        self.assertTrue((self.tmp / sdist).is_file())

    def test_pip_installs_it_into_a_venv_without_network(self):
        venv = self.tmp / "venv"
        subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", str(venv)],
                       check=True)
        env = dict(os.environ, PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
        env.pop("PYTHONPATH", None)
        r = subprocess.run([str(venv / "bin" / "pip"), "install", "--no-index",
                            str(PACKAGE_DIR)], env=env, capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        r = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import demd; print(demd.__file__); print(demd.__version__)"],
                           env=env, cwd=str(self.tmp), capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        where, version = r.stdout.split()
        self.assertTrue(where.startswith(str(venv)), where)
        self.assertEqual(version, demd.__version__)


if __name__ == "__main__":
    unittest.main(verbosity=2)
