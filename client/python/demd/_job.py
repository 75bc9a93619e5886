"""Job: one demd job (docs/service.md, "The job object")."""
import collections
import hashlib
import json
import os
import pathlib
import tempfile
import time
import urllib.parse

from ._errors import ConnectionError, Error, Timeout
from ._http import read_events
from ._progress import Bar
from ._record import _Record
_JOB_EVENTS = ("state", "progress", "end")
_CHUNK = 1 << 20
# Longer than the 15 s between demd's keep-alive comments: a stream silent this long is dead.
_STREAM_READ_TIMEOUT = 45.0


class Event(collections.namedtuple("Event", "event data")):
    """One Server-Sent Event of a job: ``event`` (``state``, ``progress``, ``series``, ``end``)
    and ``data`` (the job object as a dict; for ``series`` the new samples as columns). A
    2-tuple, so ``for name, data in job.events()`` works; ``id`` is the event's id."""

    def __new__(cls, event, data, id=None):  # noqa: A002
        self = super().__new__(cls, event, data)
        self.id = id
        return self


def _q(text):
    return urllib.parse.quote(str(text), safe="")


def _columns(answer):
    """The columns of a series answer: the members that are lists (a wrapping "series" object
    is looked into)."""
    if isinstance(answer, dict) and isinstance(answer.get("series"), dict):
        answer = answer["series"]
    if not isinstance(answer, dict):
        raise Error("series: demd answered %r, not an object of columns" % (answer,),
                    code="bad_response")
    return {k: v for k, v in answer.items() if isinstance(v, list)}


def sha256_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


class Job(_Record):
    """A job of demd. Its attributes read the job object last received (``refresh()`` asks
    demd again; ``wait()``, ``events()`` and ``cancel()`` update it too); ``data`` is that
    object as a dict."""

    # ---- the job object ----

    @property
    def progress(self):
        return self._data.get("progress")

    @property
    def summary(self):
        return self._data.get("summary")

    @property
    def error(self):
        return self._data.get("error")

    @property
    def stop_reason(self):
        return self._data.get("stop_reason")

    @property
    def priority(self):
        return self._data.get("priority")

    @property
    def sweep_id(self):
        return self._data.get("sweep")

    @property
    def deleted(self):
        return bool(self._data.get("deleted", False))

    def __repr__(self):
        return "<demd.Job %s %s %r>" % (self.id, self.state, self.name)

    @property
    def _path(self):
        return "/v1/jobs/" + _q(self.id)

    def cancel(self):
        """Cancels the job (queued: at once; running: its worker is stopped first); returns
        self with the answer's job object. A job that has ended already: demd.Error
        ``conflict``."""
        self._data = self._t.json("POST", self._path + "/cancel")
        return self

    def delete(self):
        """Deletes a queued or ended job, record and files (a running one: ``conflict``).
        Returns demd's answer ``{"id", "deleted": true, "state"}``."""
        return self._t.json("DELETE", self._path)

    # ---- waiting ----

    def events(self, timeout=None):
        """Iterates over the job's Server-Sent Events (GET /v1/jobs/{id}/events) as Event
        tuples ``(event, data)``: ``state``, ``progress``, ``series``, and last ``end`` (the
        final job object), after which the iteration stops. ``timeout``: the longest silence
        (seconds) before demd.ConnectionError (default 45; demd sends a keep-alive every
        15 s)."""
        r = self._t.open("GET", self._path + "/events", headers={"Accept": "text/event-stream"},
                         timeout=timeout or _STREAM_READ_TIMEOUT)
        with r:
            for name, text, ident in read_events(r):
                try:
                    data = json.loads(text) if text else None
                except ValueError:
                    data = text
                if name in _JOB_EVENTS and isinstance(data, dict) and data.get("id") == self.id:
                    self._data = data
                yield Event(name, data, ident)
                if name == "end":
                    return
        raise ConnectionError("the event stream of job %s closed before its end" % self.id,
                              url=r.url)

    def wait(self, timeout=None, progress=True):
        """Waits until the job has ended; returns self (check ``state``: succeeded, failed or
        cancelled). ``progress``: draw dem-client's progress line on stderr when it is a
        terminal (or a notebook). ``timeout`` in seconds: demd.Timeout when the job has not
        ended by then. Reconnects (5 tries, as dem-client) when the connection breaks, e.g.
        while demd restarts. A job deleted before it ran: demd.Error ``job_deleted``."""
        deadline = None if timeout is None else time.monotonic() + float(timeout)
        bar = Bar(progress)
        failures = 0
        try:
            while True:
                try:
                    if self._follow(deadline, timeout, bar):
                        break
                    raise ConnectionError("the event stream of job %s closed before its end"
                                          % self.id, url=self._client.url)
                except ConnectionError:
                    if deadline is not None and time.monotonic() >= deadline:
                        raise self._timeout(timeout) from None
                    failures += 1
                    if failures > 5:
                        raise
                    pause = 1.0 + failures
                    if deadline is not None:
                        pause = min(pause, max(0.0, deadline - time.monotonic()))
                    time.sleep(pause)
        except Timeout:
            # It may have ended just now (or the stream was too slow to say so): ask once.
            try:
                ended = self.refresh().done
            except Error:
                ended = False
            if not ended:
                bar.interrupt()
                raise
        except BaseException:
            bar.interrupt()
            raise
        bar.show(self._data, final=True)
        if self.deleted:
            raise Error("job %s was deleted before it ran" % self.id, code="job_deleted",
                        details={"id": self.id})
        return self

    def _timeout(self, timeout):
        return Timeout("job %s has not ended within %g s (state %s)"
                       % (self.id, timeout, self.state), job=self._data)

    def _follow(self, deadline, timeout, bar):
        """Follows one event stream; True when the end came, False when the stream closed
        before it. demd.Timeout at the deadline."""
        def read_timeout():
            if deadline is None:
                return _STREAM_READ_TIMEOUT
            return min(_STREAM_READ_TIMEOUT, max(0.001, deadline - time.monotonic()))

        r = self._t.open("GET", self._path + "/events", headers={"Accept": "text/event-stream"},
                         timeout=read_timeout())
        with r:
            events = read_events(r)
            while True:
                r.settimeout(read_timeout())
                try:
                    name, text, _ = next(events)
                except StopIteration:
                    return False
                if name in _JOB_EVENTS:
                    try:
                        data = json.loads(text)
                    except ValueError:
                        data = None
                    if isinstance(data, dict) and data.get("id") == self.id:
                        self._data = data
                        if name == "end":
                            return True
                        bar.show(data)
                if deadline is not None and time.monotonic() >= deadline:
                    raise self._timeout(timeout)

    # ---- results ----

    def files(self):
        """The job's files: a list of {"name", "size", "modified_at", "sha256"}."""
        return self._t.json("GET", self._path + "/files").get("files", [])

    def fetch(self, dest=".", files=None):
        """Downloads the job's files (default: all it has) into the folder ``dest`` (made when
        missing): each is written to NAME.part, checked against the sha256 demd lists for it
        and renamed to NAME. Returns their paths (pathlib.Path). A file that does not match
        its sha256 (twice: a file still being written may change once): demd.Error
        ``checksum_mismatch``, nothing left behind."""
        dest = pathlib.Path(dest)
        dest.mkdir(parents=True, exist_ok=True)
        listing = {f["name"]: f for f in self.files()}
        if files is None:
            names = list(listing)
        elif isinstance(files, (str, os.PathLike)):
            names = [os.fspath(files)]
        else:
            names = [os.fspath(n) for n in files]
        paths = []
        for name in names:
            for attempt in range(2):
                expected = listing.get(name)
                part = dest / (name + ".part")
                target = dest / name
                try:
                    sha, size = self._download(name, part)
                    if expected is None:  # written since the listing
                        listing = {f["name"]: f for f in self.files()}
                        expected = listing.get(name)
                    if expected is not None and sha == expected.get("sha256") and \
                            size == expected.get("size", size):
                        os.replace(part, target)
                        break
                finally:
                    if part.exists():
                        part.unlink()
                if attempt == 0:  # it may have changed on the server: list again, once more
                    listing = {f["name"]: f for f in self.files()}
                    continue
                raise Error("%s of job %s: checksum mismatch (got %s, demd says %s)"
                            % (name, self.id, sha, expected.get("sha256") if expected else None),
                            code="checksum_mismatch",
                            details={"id": self.id, "file": name, "sha256": sha})
            paths.append(target)
        return paths

    def _download(self, name, part):
        h = hashlib.sha256()
        size = 0
        with self._t.open("GET", self._path + "/files/" + _q(name),
                          headers={"Accept": "*/*"}) as r, open(part, "wb") as f:
            while True:
                block = r.read(_CHUNK)
                if not block:
                    break
                f.write(block)
                h.update(block)
                size += len(block)
            length = r.headers.get("Content-Length")
        if length is not None and length.isdigit() and int(length) != size:
            raise ConnectionError("%s of job %s: the download ended after %d of %s bytes"
                                  % (name, self.id, size, length), url=self._client.url)
        return h.hexdigest(), size

    def series(self, since=None, fields=None, page_size=None):
        """The job's time series (GET /v1/jobs/{id}/series): a dict of columns (lists), ``step``
        always, then every column or those named in ``fields`` (``time``,
        ``kinetic_energy``, ``mean_height_normalised``, ...), for the samples with step >
        ``since``. Live while the job runs (the samples so far), from result.h5 once it has
        ended. Asks page after page (``page_size`` samples each, default demd's) until demd
        has no more."""
        if isinstance(fields, str):
            fields = [f for f in fields.split(",") if f]
        field_list = ",".join(fields) if fields else None
        cols = None
        cursor = since
        while True:
            answer = self._t.json("GET", self._path + "/series", query={
                "since": cursor, "fields": field_list, "limit": page_size})
            page = _columns(answer)
            steps = page.get("step", [])
            if cols is None:
                cols = {k: [] for k in page}
            if not steps:
                break
            for k, v in page.items():
                cols.setdefault(k, []).extend(v)
            if cursor is not None and steps[-1] <= cursor:
                break  # no progress: do not ask forever
            cursor = steps[-1]
        cols = cols or {}
        cols.setdefault("step", [])
        return cols

    def analysis(self):
        """The analyses of the relaxed (and input) packing, as result.h5's /analysis
        (GET /v1/jobs/{id}/analysis): {"neighbours": {"r", "initial", "final"}, "rdf": {...},
        ...}. Before result.h5 exists: demd.Error ``not_found``."""
        return self._t.json("GET", self._path + "/analysis")

    def result(self, dest=None):
        """Fetches result.h5 (into ``dest``, default a new temporary folder; a copy already
        there with the right sha256 is used as it is) and opens it with h5py, read-only."""
        import h5py  # only here: the package needs no h5py otherwise

        if dest is None:
            dest = tempfile.mkdtemp(prefix="demd-%s-" % self.id)
        dest = pathlib.Path(dest)
        path = dest / "result.h5"
        listing = {f["name"]: f for f in self.files()}
        if "result.h5" not in listing:
            raise Error("job %s has no result.h5 (state %s)" % (self.id, self.state),
                        code="not_found", details={"id": self.id, "file": "result.h5"})
        if not (path.is_file() and sha256_file(path) == listing["result.h5"].get("sha256")):
            self.fetch(dest, ["result.h5"])
        return h5py.File(path, "r")
