"""Sweep: one job per point of a table of parameters (docs/service.md, "Sweeps")."""
import csv
import io
import json
import time

from ._errors import Timeout
from ._job import Job, _q
from ._record import _Record

# table.csv columns that are always text.
_TEXT_COLUMNS = ("id", "state", "stop_reason")


def _value(text):
    """A table.csv field: empty -> None, JSON (numbers, true, [..]) -> its value, else text."""
    if text == "":
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


class Sweep(_Record):
    """A sweep of demd. Its attributes read the sweep object last received (``refresh()`` asks
    again); ``data`` is that object as a dict."""

    @property
    def mode(self):
        return self._data.get("mode")

    @property
    def counts(self):
        return self._data.get("counts")

    @property
    def size(self):
        return self._data.get("size")

    def __repr__(self):
        return "<demd.Sweep %s %s %r, %s jobs>" % (self.id, self.state, self.name, self.size)

    @property
    def _path(self):
        return "/v1/sweeps/" + _q(self.id)

    def _order(self):
        if not isinstance(self._data.get("jobs"), list):
            self.refresh()
        return [j["id"] for j in self._data.get("jobs", [])]

    def jobs(self):
        """The sweep's jobs (full job objects), in sweep order."""
        order = self._order()
        found = {j.id: j for j in self._client.jobs(sweep=self.id)}
        return [found[i] for i in order if i in found]

    def wait(self, timeout=None, progress=True):
        """Waits until every job of the sweep has ended (each in turn, as ``dem-client sweep
        --wait``); returns self, refreshed. demd.Timeout after ``timeout`` seconds."""
        deadline = None if timeout is None else time.monotonic() + float(timeout)
        for job_id in self._order():
            job = Job(self._client, {"id": job_id})
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                job.wait(timeout=remaining, progress=progress)
            except Timeout:
                self.refresh()
                raise Timeout("sweep %s has not ended within %g s (%s)"
                              % (self.id, timeout, self.counts), job=self._data) from None
        return self.refresh()

    def table_csv(self):
        """table.csv as text (RFC 4180, CRLF)."""
        return self._t.request("GET", self._path + "/table.csv",
                               headers={"Accept": "text/csv"}).decode("utf-8")

    def table(self, raw=False):
        """table.csv as a list of dicts, one a job in sweep order, keyed by the header. Numbers
        (and other JSON values of the parameters) are read as such and empty fields are None;
        ``raw=True`` keeps every field as the text it is."""
        rows = list(csv.DictReader(io.StringIO(self.table_csv(), newline="")))
        if raw:
            return rows
        return [{k: (v if k in _TEXT_COLUMNS else _value(v)) for k, v in row.items()}
                for row in rows]

    def cancel(self):
        """Cancels every queued job and asks every running one to stop; returns self."""
        self._data = self._t.json("POST", self._path + "/cancel")
        return self

    def delete(self):
        """Deletes the sweep and its jobs (a running job: demd.Error ``conflict``)."""
        return self._t.json("DELETE", self._path)
