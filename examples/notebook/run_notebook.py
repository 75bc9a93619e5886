#!/usr/bin/python3
"""Runs examples/notebook/relax-2k.ipynb from start to end, its figures into OUT_DIR.

    /usr/bin/python3 examples/notebook/run_notebook.py OUT_DIR [--notebook NB] [--script]
        [--timeout SECONDS] [--own-daemon]

The notebook talks to $DEMD_URL when it is set (and --own-daemon is not given); otherwise this
script starts a private demd
(on 127.0.0.1, free ports, a temporary data folder) and stops it at the end. demd is $DEMD_BIN,
else BUILD_DIR/server/daemon/demd (BUILD_DIR: $BUILD_DIR, else build/ at the repository root);
the worker $DEM_WORKER_BIN, else the one beside demd.

The notebook runs in a Jupyter kernel with nbclient (Debian's python3-nbclient and
python3-ipykernel); the executed notebook, with its outputs, is written to
OUT_DIR/relax-2k.ipynb. Without nbclient (or with --script) its code cells run in order as one
script. Exit status 0 when every cell ran and the figures fig2-relaxation.png,
fig3-neighbours.png and fig4-rdf.png are in OUT_DIR.
"""
import argparse
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent
FIGURES = ("fig2-relaxation.png", "fig3-neighbours.png", "fig4-rdf.png")


def run_with_nbclient(notebook, out, timeout):
    import nbclient
    import nbformat

    nb = nbformat.read(str(notebook), as_version=4)
    client = nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                                     resources={"metadata": {"path": str(notebook.parent)}})
    try:
        client.execute()
    finally:
        nbformat.write(nb, str(out / notebook.name))
    print("executed notebook: %s" % (out / notebook.name))


def run_as_script(notebook, out):
    """The code cells in order, in one namespace, from the notebook's folder (IPython's % and !
    lines at the start of a line skipped)."""
    cells = json.loads(notebook.read_text())["cells"]
    namespace = {"__name__": "__main__", "__file__": str(notebook)}
    cwd = os.getcwd()
    os.chdir(notebook.parent)
    try:
        for k, cell in enumerate(cells):
            if cell.get("cell_type") != "code":
                continue
            source = cell["source"]
            source = "".join(source) if isinstance(source, list) else source
            lines = [ln for ln in source.splitlines() if not ln.startswith(("%", "!"))]
            print("--- cell %d" % k, flush=True)
            exec(compile("\n".join(lines) + "\n", "%s[cell %d]" % (notebook.name, k), "exec"),
                 namespace)
    finally:
        os.chdir(cwd)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", help="folder for the figures and the executed notebook")
    parser.add_argument("--notebook", default=str(HERE / "relax-2k.ipynb"))
    parser.add_argument("--script", action="store_true",
                        help="run the code cells as a script, without a Jupyter kernel")
    parser.add_argument("--timeout", type=int, default=1800, help="seconds per cell")
    parser.add_argument("--own-daemon", action="store_true",
                        help="start a private demd even when $DEMD_URL is set (tests)")
    args = parser.parse_args()
    out = pathlib.Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    notebook = pathlib.Path(args.notebook).resolve()
    for name in FIGURES:
        (out / name).unlink(missing_ok=True)

    sys.path.insert(0, str(REPO / "client" / "python"))
    import demd

    # What the notebook (and its kernel, started from this environment) reads.
    os.environ["DEMD_FIGURES"] = str(out)
    os.environ.setdefault("DEMD_REPO", str(REPO))
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(REPO / "client" / "python")] + [p for p in os.environ.get("PYTHONPATH", "").split(
            os.pathsep) if p])
    scratch = tempfile.mkdtemp(prefix="run-notebook-")
    os.environ["JUPYTER_RUNTIME_DIR"] = os.path.join(scratch, "jupyter-runtime")
    os.environ["IPYTHONDIR"] = os.path.join(scratch, "ipython")
    os.environ.setdefault("MPLCONFIGDIR", os.path.join(scratch, "matplotlib"))
    os.environ.setdefault("PYDEVD_DISABLE_FILE_VALIDATION", "1")  # ipykernel's debugger notice

    daemon = None
    if args.own_daemon or not os.environ.get("DEMD_URL"):
        build = pathlib.Path(os.environ.get("BUILD_DIR") or REPO / "build")
        daemon = demd.LocalDaemon(
            demd_bin=os.environ.get("DEMD_BIN") or build / "server" / "daemon" / "demd",
            worker_bin=os.environ.get("DEM_WORKER_BIN"), workers=1, threads_per_worker=2)
        daemon.start()
        os.environ["DEMD_URL"] = daemon.url
        print("started demd at %s (data %s)" % (daemon.url, daemon.data_dir), flush=True)
    start = time.monotonic()
    try:
        use_script = args.script
        if not use_script:
            try:
                import nbclient  # noqa: F401
                import nbformat  # noqa: F401
            except ImportError as e:
                print("nbclient unavailable (%s): running the code cells as a script" % e)
                use_script = True
        if use_script:
            run_as_script(notebook, out)
        else:
            run_with_nbclient(notebook, out, args.timeout)
    finally:
        if daemon is not None:
            daemon.stop()
        shutil.rmtree(scratch, ignore_errors=True)
    missing = [n for n in FIGURES if not (out / n).is_file() or (out / n).stat().st_size == 0]
    if missing:
        print("missing figures in %s: %s" % (out, ", ".join(missing)), file=sys.stderr)
        return 1
    print("ran %s in %.1f s; figures: %s" % (notebook.name, time.monotonic() - start,
                                            ", ".join(str(out / n) for n in FIGURES)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
