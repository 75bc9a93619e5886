#!/usr/bin/env python3
"""The layering rules of the source tree as a check: fails (exit 1, each offending line named)
when a C++ file includes a header it must not.

  engine/         includes neither proto/ nor server/ (the DEM library knows no job spec,
                  storage or network)
  proto/          includes neither engine/ nor server/ (the formats are shared by all)
  server/daemon/  includes neither engine/ nor server/worker/ (demd runs jobs only through
                  dem-worker processes)

An include is resolved as the compiler does: relative to the including file's folder first, then
to the repository root (the include path every target has). Usage:

  check_include_rules.py [ROOT]     check the tree at ROOT (default: this repository)
  check_include_rules.py --self-test
                                    check a temporary tree with one breach of each rule (each
                                    must be reported) and one without (must pass)
"""
import os
import re
import sys
import tempfile

RULES = [
    ("engine/", ("proto/", "server/")),
    ("proto/", ("engine/", "server/")),
    ("server/daemon/", ("engine/", "server/worker/")),
]
SOURCES = (".hpp", ".cpp", ".h", ".cc", ".hh", ".cxx", ".inc", ".ipp")
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]')


def resolve(root, including, name):
    """The repository-relative path (with '/') of an included name, or None if outside."""
    here = os.path.dirname(os.path.join(root, including))
    for base in (here, root):
        candidate = os.path.normpath(os.path.join(base, name))
        if os.path.exists(candidate):
            break
    else:  # a header not there (yet): a ./ or ../ path from the file's folder, else the root's
        base = here if name.startswith(("./", "../")) else root
        candidate = os.path.normpath(os.path.join(base, name))
    rel = os.path.relpath(candidate, root).replace(os.sep, "/")
    return None if rel.startswith("../") else rel


def breaches(root):
    """Every forbidden include under root: [(file, line number, included, rule)]."""
    found = []
    for source, forbidden in RULES:
        top = os.path.join(root, source)
        for folder, _, files in os.walk(top):
            for name in sorted(files):
                if not name.endswith(SOURCES):
                    continue
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, root).replace(os.sep, "/")
                with open(path, encoding="utf-8", errors="replace") as f:
                    for number, line in enumerate(f, 1):
                        m = INCLUDE.match(line)
                        if not m:
                            continue
                        target = resolve(root, rel, m.group(2))
                        if target and target.startswith(forbidden):
                            found.append((rel, number, m.group(2),
                                          "%s includes none of %s" % (source,
                                                                      ", ".join(forbidden))))
    return found


def check(root):
    found = breaches(root)
    for rel, number, name, rule in found:
        print("%s:%d: includes %s (rule: %s)" % (rel, number, name, rule))
    if not found:
        print("include rules hold in %s" % root)
    return 1 if found else 0


def self_test():
    """One breach of each forbidden pair, written each way an include can be spelled, in a
    temporary tree: each must be found, and the allowed includes must not be."""
    files = {
        "engine/a.hpp": '#include "proto/job_spec.hpp"\n',
        "engine/b.cpp": '#include <server/h5/h5_file.hpp>\n',
        "engine/analysis/c.cpp": '#  include "../../server/worker/job_setup.hpp"\n',
        "proto/d.cpp": '#include "engine/vec3.hpp"\n',
        "proto/e.hpp": '#include "../server/daemon/store.hpp"\n',
        "server/daemon/f.cpp": '#include "engine/simulation.hpp"\n',
        "server/daemon/g.cpp": '#include "server/worker/job_runner.hpp"\n',
        "server/daemon/h.cpp": '#include "../worker/stages.hpp"\n',
        # Allowed: within a layer, proto/ and server/h5/ from the daemon, anything from the worker.
        "engine/ok.cpp": '#include "engine/vec3.hpp"\n#include "vec3.hpp"\n#include <vector>\n',
        "server/daemon/ok.cpp": '#include "proto/job_spec.hpp"\n#include "server/h5/h5_file.hpp"\n'
                                '#include "store.hpp"\n',
        "server/worker/ok.cpp": '#include "engine/simulation.hpp"\n#include "proto/codec.hpp"\n',
        "proto/ok.cpp": '#include "proto/codec.hpp"\n#include <nlohmann/json.hpp>\n',
    }
    expected = {"engine/a.hpp", "engine/b.cpp", "engine/analysis/c.cpp", "proto/d.cpp",
                "proto/e.hpp", "server/daemon/f.cpp", "server/daemon/g.cpp", "server/daemon/h.cpp"}
    with tempfile.TemporaryDirectory(prefix="dem-include-rules-") as root:
        for rel, text in files.items():
            os.makedirs(os.path.dirname(os.path.join(root, rel)), exist_ok=True)
            with open(os.path.join(root, rel), "w") as f:
                f.write(text)
        got = {rel for rel, _, _, _ in breaches(root)}
        # The same tree without the breaches passes.
        for rel in expected:
            os.remove(os.path.join(root, rel))
        clean = breaches(root)
    ok = got == expected and not clean
    print("self-test: breaches found %s, expected %s; after removing them: %s -> %s"
          % (sorted(got), sorted(expected), clean or "none", "ok" if ok else "FAILED"))
    return 0 if ok else 1


if __name__ == "__main__":
    if sys.argv[1:] == ["--self-test"]:
        sys.exit(self_test())
    sys.exit(check(os.path.abspath(sys.argv[1]) if len(sys.argv) > 1 else
                   os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))))
