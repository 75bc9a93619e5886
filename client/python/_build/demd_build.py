"""A tiny in-tree PEP 517 build backend for the demd package (standard library only), so that
``pip install ./client/python`` works without network: pip's build isolation would otherwise
download setuptools. Writes the wheel (and sdist, and a PEP 660 editable wheel) by hand.

Hooks: build_wheel, build_sdist, build_editable, get_requires_for_build_*,
prepare_metadata_for_build_wheel / _editable.
"""
import base64
import hashlib
import io
import os
import re
import tarfile
import time
import zipfile

NAME = "demd"
SUMMARY = "Python client of demd, the DEM (discrete element method) job daemon"
REQUIRES_PYTHON = ">=3.9"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(ROOT, NAME)
TAG = "py3-none-any"
# Reproducible archives: a fixed time stamp (1980-01-01, the earliest a zip can hold), unless
# SOURCE_DATE_EPOCH says otherwise.
_EPOCH = int(os.environ.get("SOURCE_DATE_EPOCH", "315532800"))


def _version():
    with open(os.path.join(PACKAGE, "__init__.py"), encoding="utf-8") as f:
        m = re.search(r'^__version__\s*=\s*"([^"]+)"', f.read(), re.M)
    if not m:
        raise RuntimeError("no __version__ in %s/__init__.py" % PACKAGE)
    return m.group(1)


def _dist_info():
    return "%s-%s.dist-info" % (NAME, _version())


def _metadata():
    readme = os.path.join(ROOT, "README.md")
    text = ("Metadata-Version: 2.1\nName: %s\nVersion: %s\nSummary: %s\nRequires-Python: %s\n"
            "License: see the demd repository\n" % (NAME, _version(), SUMMARY, REQUIRES_PYTHON))
    if os.path.exists(readme):
        with open(readme, encoding="utf-8") as f:
            text += "Description-Content-Type: text/markdown\n\n" + f.read()
    return text


def _wheel_file():
    return ("Wheel-Version: 1.0\nGenerator: demd_build\nRoot-Is-Purelib: true\nTag: %s\n" % TAG)


def _package_files():
    """(path in the wheel, path on disk) for every .py of the package, sorted."""
    out = []
    for folder, dirs, files in os.walk(PACKAGE):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py") or name == "py.typed":
                disk = os.path.join(folder, name)
                out.append((os.path.relpath(disk, ROOT).replace(os.sep, "/"), disk))
    return out


def _record_line(arcname, data):
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return "%s,sha256=%s,%d" % (arcname, digest, len(data))


def _write_wheel(directory, entries):
    """entries: (arcname, bytes). Adds the dist-info files and RECORD; returns the file name."""
    dist_info = _dist_info()
    entries = list(entries) + [
        (dist_info + "/METADATA", _metadata().encode("utf-8")),
        (dist_info + "/WHEEL", _wheel_file().encode("utf-8")),
        (dist_info + "/top_level.txt", (NAME + "\n").encode("utf-8")),
    ]
    record = [_record_line(a, d) for a, d in entries] + [dist_info + "/RECORD,,"]
    entries.append((dist_info + "/RECORD", ("\n".join(record) + "\n").encode("utf-8")))
    filename = "%s-%s-%s.whl" % (NAME, _version(), TAG)
    path = os.path.join(directory, filename)
    stamp = time.gmtime(max(_EPOCH, 315532800))[:6]
    with zipfile.ZipFile(path + ".part", "w", zipfile.ZIP_DEFLATED) as z:
        for arcname, data in entries:
            info = zipfile.ZipInfo(arcname, date_time=stamp)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    os.replace(path + ".part", path)
    return filename


def _read(path):
    with open(path, "rb") as f:
        return f.read()


# ---- PEP 517 ----

def get_requires_for_build_wheel(config_settings=None):
    return []


def get_requires_for_build_sdist(config_settings=None):
    return []


def get_requires_for_build_editable(config_settings=None):
    return []


def prepare_metadata_for_build_wheel(metadata_directory, config_settings=None):
    dist_info = _dist_info()
    target = os.path.join(metadata_directory, dist_info)
    os.makedirs(target, exist_ok=True)
    with open(os.path.join(target, "METADATA"), "w", encoding="utf-8") as f:
        f.write(_metadata())
    with open(os.path.join(target, "WHEEL"), "w", encoding="utf-8") as f:
        f.write(_wheel_file())
    return dist_info


prepare_metadata_for_build_editable = prepare_metadata_for_build_wheel


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    return _write_wheel(wheel_directory, [(a, _read(d)) for a, d in _package_files()])


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    """PEP 660: a wheel holding only a .pth file that puts this folder on sys.path."""
    return _write_wheel(wheel_directory, [("_%s_editable.pth" % NAME, (ROOT + "\n").encode())])


def build_sdist(sdist_directory, config_settings=None):
    base = "%s-%s" % (NAME, _version())
    filename = base + ".tar.gz"
    path = os.path.join(sdist_directory, filename)
    files = [(a, d) for a, d in _package_files()]
    for extra in ("pyproject.toml", "README.md", os.path.join("_build", "demd_build.py")):
        disk = os.path.join(ROOT, extra)
        if os.path.exists(disk):
            files.append((extra.replace(os.sep, "/"), disk))
    pkg_info = _metadata().encode("utf-8")

    def add(tar, arcname, data):
        info = tarfile.TarInfo(base + "/" + arcname)
        info.size = len(data)
        info.mtime = _EPOCH
        info.mode = 0o644
        tar.addfile(info, io.BytesIO(data))

    with tarfile.open(path + ".part", "w:gz", format=tarfile.PAX_FORMAT) as tar:
        add(tar, "PKG-INFO", pkg_info)
        for arcname, disk in sorted(files):
            add(tar, arcname, _read(disk))
    os.replace(path + ".part", path)
    return filename
