"""Client: demd's HTTP/JSON API (docs/service.md, "HTTP")."""
import copy
import json
import os
import pathlib
import secrets

from ._errors import ConnectionError, Error
from ._http import DEFAULT_URL, Transport
from ._job import Job, _q
from ._sweep import Sweep

_PAGE = 1000  # jobs per page of job.list (demd allows 1 to 10000)


def read_token_file(path):
    """The token in a file, read as dem-client's --token-file reads it: trailing blanks and
    line ends dropped, then the first line."""
    with open(path, "r", encoding="utf-8") as f:
        text = f.read()
    return text.rstrip("\r\n ").split("\n", 1)[0]


def _resolve_token(token, token_file):
    if token:
        return token
    if token_file:
        return read_token_file(token_file)
    env = os.environ.get("DEM_TOKEN")
    if env:
        return env
    env_file = os.environ.get("DEM_TOKEN_FILE")
    if env_file:
        return read_token_file(env_file)
    return None


def _read_spec(spec):
    """(spec as a fresh dict, the folder its relative packing path is taken from)."""
    if isinstance(spec, dict):
        return copy.deepcopy(spec), pathlib.Path.cwd()
    if isinstance(spec, (str, os.PathLike)):
        path = pathlib.Path(spec)
        text = path.read_text(encoding="utf-8")
        try:
            doc = json.loads(text)
        except ValueError as e:
            raise Error("%s: %s" % (path, e), code="bad_spec", details={"file": str(path)}) \
                from None
        if not isinstance(doc, dict):
            raise Error("%s: the spec must be a JSON object" % path, code="bad_spec",
                        details={"file": str(path)})
        return doc, path.resolve().parent
    raise TypeError("spec must be a dict or the path of a JSON file, not %s"
                    % type(spec).__name__)


class Client:
    """A connection to demd's HTTP API.

    ``url``: demd's HTTP address (``http://HOST:PORT`` or ``HOST:PORT``), default ``$DEMD_URL``,
    else ``http://127.0.0.1:8741``. ``token``: the bearer token, default ``token_file`` (read as
    dem-client's ``--token-file``: its first line), else ``$DEM_TOKEN``, else the file named by
    ``$DEM_TOKEN_FILE``, else none. ``timeout``: seconds to wait for an answer (not for a job:
    see Job.wait).
    """

    def __init__(self, url=None, token=None, token_file=None, timeout=60.0):
        url = url or os.environ.get("DEMD_URL") or DEFAULT_URL
        self._transport = Transport(url, _resolve_token(token, token_file), timeout)

    @property
    def url(self):
        return self._transport.url

    def __repr__(self):
        return "<demd.Client %s>" % self.url

    def health(self):
        """GET /v1/health: {"status", "version", "uptime_seconds", "queued", "running", ...}
        (no token needed)."""
        return self._transport.json("GET", "/v1/health")

    # ---- inputs and jobs ----

    def upload(self, path=None, text=None, name=None, columns=None):
        """Uploads a packing text (the file ``path``, or ``text``); returns demd's answer
        {"id", "name", "size", "spheres", "sha256", "created_at"}. ``name`` defaults to the
        file's name; ``columns`` is its layout, as packing.columns."""
        if (path is None) == (text is None):
            raise TypeError("upload: give path or text")
        if path is not None:
            data = pathlib.Path(path).read_bytes()
            name = name or pathlib.Path(path).name
        else:
            data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
        query = {"name": name}
        if columns is not None:
            query["columns"] = ",".join(columns) if not isinstance(columns, str) else columns
        return self._transport.json("POST", "/v1/inputs", query=query, body=data,
                                    headers={"Content-Type": "text/plain; charset=utf-8"})

    def _prepare(self, spec, packing):
        """The spec ready to send: its packing file (``packing``, relative to here, or
        packing.path, relative to the spec file) uploaded and named by its input id, as
        dem-client does."""
        doc, base = _read_spec(spec)
        upload = None
        if packing is not None:
            upload = pathlib.Path(packing)
        else:
            p = doc.get("packing")
            if isinstance(p, dict) and isinstance(p.get("path"), str):
                upload = pathlib.Path(p["path"])
                if not upload.is_absolute():
                    upload = base / upload
        if upload is None:
            return doc
        p = doc.get("packing")
        columns = p.get("columns") if isinstance(p, dict) else None
        answer = self.upload(upload, name=upload.name, columns=columns)
        doc["packing"] = {"input": answer["id"]}
        if columns is not None:
            doc["packing"]["columns"] = columns
        return doc

    def _post_retrying(self, path, body):
        """POST with an idempotency key: retried once after a lost connection (the same
        answer comes back)."""
        try:
            return self._transport.json("POST", path, body=body)
        except ConnectionError:
            return self._transport.json("POST", path, body=body)

    def submit(self, spec, packing=None, priority=0, idempotency_key=None):
        """Submits a job; returns it (a Job, usually ``queued``).

        ``spec``: a dict or the path of a JSON file (docs/job-spec.md). A packing
        ``{"path": F}`` (F relative to the spec file; for a dict, to the current folder) is
        uploaded first and the spec names the upload (``{"input": ID}``, with its ``columns``);
        ``packing``: a packing file to upload and use instead. ``idempotency_key``: a random
        one by default; a lost connection is retried once with it."""
        doc = self._prepare(spec, packing)
        body = {"spec": doc, "priority": int(priority),
                "idempotency_key": idempotency_key or secrets.token_hex(16)}
        return Job(self, self._post_retrying("/v1/jobs", body))

    def job(self, id):  # noqa: A002
        """The job with this id (demd.Error ``not_found`` when there is none)."""
        if isinstance(id, Job):
            id = id.id  # noqa: A001
        return Job(self, self._transport.json("GET", "/v1/jobs/" + _q(id)))

    def jobs(self, state=None, name=None, limit=None, sweep=None, since=None, page_size=None):
        """Jobs, newest first: all of them, or the first ``limit``; filtered by ``state``,
        ``name`` (a prefix), ``sweep`` (an id) and ``since`` (RFC 3339: submitted at or after).
        Follows demd's pages (``page_size`` jobs each, default 1000)."""
        if isinstance(sweep, Sweep):
            sweep = sweep.id
        query = {"state": state, "name": name, "sweep": sweep, "since": since}
        return [Job(self, j) for j in self._pages("/v1/jobs", "jobs", query, limit, page_size)]

    # ---- sweeps ----

    def sweep(self, spec, parameters, mode="product", name=None, priority=0,
              idempotency_key=None):
        """Submits a sweep: one job per point of ``parameters`` ({dotted path: [values]}), their
        Cartesian product (``mode="product"``) or the lists paired (``"zip"``). The spec's
        packing file is uploaded first, as submit() does. Returns the Sweep."""
        doc = self._prepare(spec, None)
        params = {}
        for path, values in dict(parameters).items():
            if isinstance(values, (str, bytes, dict)) or not hasattr(values, "__iter__"):
                raise TypeError("sweep: parameters[%r] must be a list of values" % path)
            params[path] = list(values)
        body = {"spec": doc, "parameters": params, "mode": mode, "priority": int(priority),
                "idempotency_key": idempotency_key or secrets.token_hex(16)}
        if name is not None:
            body["name"] = name
        return Sweep(self, self._post_retrying("/v1/sweeps", body))

    def get_sweep(self, id):  # noqa: A002
        """The sweep with this id, with its jobs (demd.Error ``not_found`` when none)."""
        return Sweep(self, self._transport.json("GET", "/v1/sweeps/" + _q(id)))

    def sweeps(self, limit=None, page_size=None):
        """Sweeps, newest first (without their jobs: ``refresh()`` one for them)."""
        return [Sweep(self, s)
                for s in self._pages("/v1/sweeps", "sweeps", {}, limit, page_size)]

    def _pages(self, path, key, query, limit, page_size):
        """The objects under ``key`` of a list route, newest first, following ``next_cursor``
        pages (``page_size`` each, default 1000) until ``limit`` or the last page."""
        out = []
        cursor = None
        while True:
            n = page_size or _PAGE
            if limit is not None:
                n = min(n, limit - len(out))
                if n <= 0:
                    break
            answer = self._transport.json("GET", path,
                                          query=dict(query, limit=n, cursor=cursor))
            page = answer.get(key, [])
            out.extend(page)
            cursor = answer.get("next_cursor")
            if not cursor or not page:
                break
        return out if limit is None else out[:limit]
