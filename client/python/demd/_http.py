"""HTTP/1.1 to demd with the standard library (http.client): one connection per request, the
bearer token, demd's error envelope turned into demd.Error, Server-Sent Events."""
import http.client
import json
import socket
import urllib.parse

from ._errors import ConnectionError, Error

DEFAULT_URL = "http://127.0.0.1:8741"
USER_AGENT = "demd-python"


def _json_default(value):
    # numpy scalars and arrays (and anything else with .tolist()/.item()), without importing numpy.
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, (set, frozenset, tuple, range)):
        return list(value)
    raise TypeError("%s is not JSON serialisable" % type(value).__name__)


def dumps(value):
    return json.dumps(value, default=_json_default, allow_nan=False).encode("utf-8")


def normalise_url(url):
    """``host:port`` or ``http://host:port[/prefix]`` -> ``http://host:port[/prefix]``."""
    url = url.strip()
    if "://" not in url:
        url = "http://" + url
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise ValueError("demd URL %r: the scheme must be http or https" % url)
    if not parts.hostname:
        raise ValueError("demd URL %r has no host" % url)
    return urllib.parse.urlunsplit((parts.scheme, parts.netloc, parts.path.rstrip("/"), "", ""))


class Response:
    """An answer whose body is read by the caller (files, event streams). Close it (or use it
    as a context manager) when done."""

    def __init__(self, conn, resp, url):
        self._conn = conn
        self._resp = resp
        self.url = url
        self.status = resp.status
        self.headers = resp.headers

    def read(self, n=-1):
        try:
            return self._resp.read(n) if n is not None and n >= 0 else self._resp.read()
        except (OSError, http.client.HTTPException) as e:
            raise _lost(self.url, e) from e

    def readline(self):
        try:
            return self._resp.readline()
        except (OSError, http.client.HTTPException) as e:
            raise _lost(self.url, e) from e

    def settimeout(self, seconds):
        sock = self._conn.sock
        if sock is not None:
            sock.settimeout(seconds)

    def close(self):
        try:
            self._resp.close()
        finally:
            self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _lost(url, e):
    if isinstance(e, socket.timeout):
        err = ConnectionError("no answer from demd at %s within the timeout" % url, url=url)
    else:
        err = ConnectionError("connection to demd at %s lost: %s" % (url, _describe(e)), url=url)
    err.__cause__ = e
    return err


def _describe(e):
    text = str(e)
    return text if text else type(e).__name__


def error_from_answer(status, body, url):
    """demd's envelope {"error": {"code", "message", "details"}} -> demd.Error."""
    try:
        doc = json.loads(body.decode("utf-8"))
    except (ValueError, UnicodeDecodeError):
        doc = None
    if isinstance(doc, dict) and isinstance(doc.get("error"), dict):
        e = doc["error"]
        details = e.get("details")
        return Error(str(e.get("message", "")), code=str(e.get("code", "error")),
                     http_status=status, details=details if isinstance(details, dict) else {})
    text = body.decode("utf-8", "replace").strip()[:500]
    return Error("HTTP %d from %s%s" % (status, url, (": " + text) if text else ""),
                 code="http_%d" % status, http_status=status)


class Transport:
    def __init__(self, url, token=None, timeout=60.0):
        self.url = normalise_url(url)
        parts = urllib.parse.urlsplit(self.url)
        self._https = parts.scheme == "https"
        self._host = parts.hostname
        self._port = parts.port or (443 if self._https else 80)
        self._prefix = parts.path
        self.token = token
        self.timeout = timeout

    def _target(self, path, query):
        target = self._prefix + path
        if query:
            items = [(k, v) for k, v in query.items() if v is not None]
            if items:
                target += "?" + urllib.parse.urlencode(items, quote_via=urllib.parse.quote,
                                                       safe=",")
        return target

    def _connection(self, timeout):
        cls = http.client.HTTPSConnection if self._https else http.client.HTTPConnection
        return cls(self._host, self._port, timeout=timeout)

    def open(self, method, path, query=None, body=None, headers=None, timeout=None):
        """Sends one request; returns a Response with the body unread (status < 400), or raises
        demd.Error (the error envelope) / demd.ConnectionError."""
        timeout = self.timeout if timeout is None else timeout
        target = self._target(path, query)
        url = self.url + target[len(self._prefix):]
        h = {"User-Agent": USER_AGENT, "Accept": "application/json"}
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        if isinstance(body, str):
            body = body.encode("utf-8")
        if body is not None:
            h.setdefault("Content-Type", "application/json")
        if headers:
            h.update(headers)
        conn = self._connection(timeout)
        try:
            conn.connect()
        except (OSError, http.client.HTTPException) as e:
            conn.close()
            raise ConnectionError("cannot connect to demd at %s: %s" % (self.url, _describe(e)),
                                  url=self.url) from e
        try:
            conn.request(method, target, body=body, headers=h)
            resp = conn.getresponse()
        except (OSError, http.client.HTTPException) as e:
            conn.close()
            raise _lost(url, e) from e
        r = Response(conn, resp, url)
        if resp.status >= 400:
            try:
                data = r.read()
            finally:
                r.close()
            raise error_from_answer(resp.status, data, url)
        return r

    def request(self, method, path, query=None, body=None, headers=None, timeout=None):
        """The whole body of the answer (bytes)."""
        with self.open(method, path, query, body, headers, timeout) as r:
            return r.read()

    def json(self, method, path, query=None, body=None, headers=None, timeout=None):
        """The answer parsed as JSON; a JSON ``body`` is sent encoded."""
        if body is not None and not isinstance(body, (bytes, bytearray, str)):
            body = dumps(body)
        data = self.request(method, path, query, body, headers, timeout)
        try:
            return json.loads(data.decode("utf-8"))
        except (ValueError, UnicodeDecodeError) as e:
            raise Error("demd at %s answered %s %s with something that is not JSON: %r"
                        % (self.url, method, path, data[:200]), code="bad_response") from e


def read_events(response):
    """Parses a Server-Sent Events stream: yields (event, data_text, id) for each event
    (comments skipped). Ends when the stream closes."""
    event, data, ident = None, [], None
    while True:
        raw = response.readline()
        if not raw:
            return
        line = raw.decode("utf-8", "replace").rstrip("\r\n")
        if not line:
            if data or event is not None:
                yield (event or "message"), "\n".join(data), ident
            event, data = None, []
            continue
        if line.startswith(":"):
            continue
        field, sep, value = line.partition(":")
        if sep and value.startswith(" "):
            value = value[1:]
        if field == "event":
            event = value
        elif field == "data":
            data.append(value)
        elif field == "id":
            ident = value
