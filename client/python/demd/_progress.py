"""The progress line of Job.wait, as dem-client draws it:

    3f2a9c01d4e5b678 running [############............]  50.0%  step 12000  E/N 1.200e-07
    h/h0 0.99912  ETA 1m23s
"""
import math
import sys
import time


def _num(d, key, default=float("nan")):
    v = d.get(key) if isinstance(d, dict) else None
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


def human_duration(s):
    if not math.isfinite(s) or s < 0:
        return "?"
    t = int(round(s))
    if t >= 3600:
        return "%dh%02dm" % (t // 3600, t // 60 % 60)
    if t >= 60:
        return "%dm%02ds" % (t // 60, t % 60)
    return "%ds" % t


def progress_line(job):
    """One line for a job object (a dict)."""
    s = "%s %s" % (job.get("id", "-"), job.get("state", "-"))
    p = job.get("progress")
    if not isinstance(p, dict):
        return s
    f = min(max(_num(p, "fraction", 0.0), 0.0), 1.0)
    width = 24
    filled = int(round(f * width))
    s += " [%s%s] %5.1f%%  step %d  E/N %.3e  h/h0 %.5f  ETA %s" % (
        "#" * filled, "." * (width - filled), 100 * f, int(_num(p, "step", 0)),
        _num(p, "kinetic_energy"), _num(p, "mean_height_normalised"),
        human_duration(_num(p, "eta_seconds")))
    st = p.get("stage")
    if isinstance(st, dict):
        s += "  stage %s %s '%s'" % (st.get("index", 0), st.get("kind", "-"), st.get("name", "-"))
        for key, value in st.items():
            if key not in ("index", "kind", "name") and isinstance(value, (int, float)) \
                    and not isinstance(value, bool):
                s += " %s %.4g" % (key, value)
    return s


def _stream_kind(stream):
    """'tty' for a terminal, 'notebook' for a Jupyter kernel's stream (it honours carriage
    returns), None otherwise."""
    try:
        if stream.isatty():
            return "tty"
    except (AttributeError, ValueError):
        return None
    if type(stream).__module__.split(".")[0] == "ipykernel":
        return "notebook"
    return None


class Bar:
    """Redraws one line on stderr (a terminal, or a notebook's output at most once a second);
    silent elsewhere."""

    def __init__(self, enabled=True, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.kind = _stream_kind(self.stream) if enabled else None
        self._last = 0.0
        self._drawn = False

    def show(self, job, final=False):
        if self.kind is None:
            return
        now = time.monotonic()
        if not final and self.kind == "notebook" and now - self._last < 1.0:
            return
        self._last = now
        line = progress_line(job)
        try:
            if self.kind == "tty":
                self.stream.write("\r" + line + "\x1b[K" + ("\n" if final else ""))
            else:
                self.stream.write("\r" + line + ("\n" if final else ""))
            self.stream.flush()
        except (OSError, ValueError):
            self.kind = None
            return
        self._drawn = not final

    def interrupt(self):
        """Ends a drawn line before other text is written."""
        if self._drawn and self.kind is not None:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._drawn = False
