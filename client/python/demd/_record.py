"""What a Job and a Sweep share: the object demd last answered, and the fields both have."""

ENDED = ("succeeded", "failed", "cancelled")


class _Record:
    """An object of demd (a job, a sweep) as last received; ``data`` is it as a dict. A subclass
    gives ``_path``, the object's HTTP route."""

    def __init__(self, client, data):
        self._client = client
        self._data = dict(data)

    @property
    def data(self):
        return self._data

    @property
    def id(self):
        return self._data["id"]

    @property
    def name(self):
        return self._data.get("name")

    @property
    def state(self):
        return self._data.get("state")

    @property
    def parameters(self):
        return self._data.get("parameters")

    @property
    def done(self):
        """True once it has ended (succeeded, failed or cancelled)."""
        return self.state in ENDED

    def __eq__(self, other):
        return type(other) is type(self) and other.id == self.id

    def __hash__(self):
        return hash(self.id)

    def refresh(self):
        """Reads the object again from demd (a sweep's with its jobs); returns self."""
        self._data = self._t.json("GET", self._path)
        return self

    @property
    def _t(self):
        return self._client._transport
