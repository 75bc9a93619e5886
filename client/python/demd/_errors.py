"""The exceptions of the demd client (docs/service.md, "Errors")."""
import builtins


class Error(Exception):
    """An error answered by demd, or met on the way to it.

    ``code`` is demd's error code (``bad_spec``, ``not_found``, ``unauthorized``, ...; see
    docs/service.md, "Errors"), or one of the client's own: ``connection`` (cannot reach demd,
    or the connection broke), ``timeout`` (a wait ran out), ``checksum_mismatch`` (a fetched
    file does not match its sha256), ``bad_response`` (demd answered something that is not its
    JSON), ``job_deleted`` (the job was deleted before it ran). ``message`` is the human-readable
    text, ``http_status`` the HTTP status (None when no answer came) and ``details`` the
    envelope's ``details`` object (``field``, ``line``, ``limit``, ``id``, ...; {} when none).
    """

    def __init__(self, message, code="error", http_status=None, details=None):
        super().__init__(message)
        self.message = message
        self.code = code
        self.http_status = http_status
        self.details = dict(details) if isinstance(details, dict) else {}

    def __str__(self):
        s = "%s: %s" % (self.code, self.message)
        if self.http_status is not None:
            s += " (HTTP %d)" % self.http_status
        return s

    def __repr__(self):
        return "%s(code=%r, message=%r, http_status=%r, details=%r)" % (
            type(self).__name__, self.code, self.message, self.http_status, self.details)


class ConnectionError(Error, builtins.ConnectionError):  # noqa: A001 (shadows the builtin)
    """demd cannot be reached at ``url``, or the connection to it broke (code ``connection``).

    Also a subclass of the built-in ConnectionError."""

    def __init__(self, message, url=None):
        Error.__init__(self, message, code="connection")
        self.url = url


class Timeout(Error, builtins.TimeoutError):
    """A wait ran past its timeout (code ``timeout``). Also a subclass of the built-in
    TimeoutError. ``job`` is the last job (or sweep) object seen, when there is one."""

    def __init__(self, message, job=None):
        Error.__init__(self, message, code="timeout")
        self.job = job
