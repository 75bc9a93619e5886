"""demd: the Python client of demd, the DEM job daemon (docs/service.md).

    import demd
    c = demd.Client()                      # $DEMD_URL, else http://127.0.0.1:8741; $DEM_TOKEN
    job = c.submit("examples/cylinder-2k/spec.json").wait()
    s = job.series()                       # {"step": [...], "time": [...], ...}
    job.fetch("out/cylinder-2k")           # every file, sha256 checked

Standard library only (h5py only for Job.result()).
"""
from ._client import Client, read_token_file
from ._errors import ConnectionError, Error, Timeout  # noqa: A004 (ConnectionError)
from ._job import Event, Job
from ._record import ENDED
from ._local import LocalDaemon
from ._sweep import Sweep

__version__ = "0.1.0"

__all__ = ["Client", "Job", "Sweep", "Event", "Error", "ConnectionError", "Timeout",
           "LocalDaemon", "ENDED", "read_token_file", "__version__"]
