"""LocalDaemon: a private demd on 127.0.0.1 (free ports) for scripts, notebooks and tests."""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import tempfile
import time

from ._client import Client
from ._errors import Error


def find_demd(demd_bin=None):
    """demd's path: ``demd_bin``, else $DEMD_BIN, else $BUILD_DIR/server/daemon/demd, else
    ``demd`` on PATH."""
    candidates = [demd_bin, os.environ.get("DEMD_BIN")]
    if os.environ.get("BUILD_DIR"):
        candidates.append(os.path.join(os.environ["BUILD_DIR"], "server", "daemon", "demd"))
    for c in candidates:
        if c:
            return str(c)
    found = shutil.which("demd")
    if found:
        return found
    raise Error("demd not found: give demd_bin, or set DEMD_BIN or BUILD_DIR", code="not_found")


class LocalDaemon:
    """Starts ``demd --data-dir DIR --rpc-listen 127.0.0.1:0 --http-listen 127.0.0.1:0`` and
    reads the ports it chose from DIR/demd.json. A context manager: the daemon is stopped
    (SIGTERM) at the end, and a temporary data folder removed.

        with demd.LocalDaemon() as d:
            job = d.client().submit("examples/cylinder-2k/spec.json").wait()

    ``data_dir``: default a new temporary folder. ``worker_bin``: default $DEM_WORKER_BIN,
    else demd's own choice (dem-worker beside it). ``token_file``: require that token.
    ``args``: more flags for demd. Its log (stderr) goes to ``log_path``.
    """

    def __init__(self, data_dir=None, demd_bin=None, worker_bin=None, workers=1,
                 threads_per_worker=1, token_file=None, args=(), keep=False):
        self.demd_bin = find_demd(demd_bin)
        self.worker_bin = worker_bin or os.environ.get("DEM_WORKER_BIN") or None
        self._temp = None
        if data_dir is None:
            self._temp = tempfile.mkdtemp(prefix="demd-local-")
            data_dir = os.path.join(self._temp, "data")
            self.log_path = pathlib.Path(self._temp, "demd.log")
        else:
            self.log_path = pathlib.Path(data_dir).parent / (pathlib.Path(data_dir).name + ".log")
        self.data_dir = pathlib.Path(data_dir)
        self.workers = workers
        self.threads_per_worker = threads_per_worker
        self.token_file = token_file
        self.args = list(args)
        self.keep = keep
        self.process = None
        self.info = None

    def command(self):
        cmd = [self.demd_bin, "--data-dir", str(self.data_dir), "--rpc-listen", "127.0.0.1:0",
               "--http-listen", "127.0.0.1:0", "--workers", str(self.workers),
               "--threads-per-worker", str(self.threads_per_worker)]
        if self.worker_bin:
            cmd += ["--worker-binary", str(self.worker_bin)]
        if self.token_file:
            cmd += ["--token-file", str(self.token_file)]
        return cmd + self.args

    def start(self, timeout=30.0):
        """Starts demd and waits until it has written demd.json; returns self."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        info_path = self.data_dir / "demd.json"
        log = open(self.log_path, "ab")
        try:
            self.process = subprocess.Popen(self.command(), stdin=subprocess.DEVNULL,
                                            stdout=subprocess.DEVNULL, stderr=log)
        finally:
            log.close()
        deadline = time.monotonic() + timeout
        while True:
            code = self.process.poll()
            if code is not None:
                raise Error("demd exited with status %d at start: %s"
                            % (code, self.log_text().strip()[-2000:]), code="internal")
            try:
                info = json.loads(info_path.read_text())
                if info.get("pid") == self.process.pid:
                    self.info = info
                    return self
            except (OSError, ValueError):
                pass
            if time.monotonic() > deadline:
                self.stop()
                raise Error("demd wrote no %s within %g s: %s"
                            % (info_path, timeout, self.log_text().strip()[-2000:]),
                            code="internal")
            time.sleep(0.02)

    @property
    def url(self):
        """The HTTP address, http://127.0.0.1:PORT."""
        h = self.info["http"]
        return "http://%s:%d" % (h["host"], h["port"])

    @property
    def rpc_address(self):
        """The JSON-RPC address, HOST:PORT (for dem-client --server)."""
        r = self.info["rpc"]
        return "%s:%d" % (r["host"], r["port"])

    def client(self, token=None, **kwargs):
        """A Client for this daemon."""
        return Client(self.url, token=token, **kwargs)

    def log_text(self):
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self, timeout=90.0):
        """SIGTERM (running jobs are checkpointed and queued), then SIGKILL after ``timeout``;
        returns demd's exit status."""
        code = None
        if self.process is not None:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGTERM)
                try:
                    self.process.wait(timeout)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            code = self.process.returncode
            self.process = None
        if self._temp and not self.keep:
            shutil.rmtree(self._temp, ignore_errors=True)
            self._temp = None
        return code

    def __enter__(self):
        if self.process is None:
            self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
