"""Session-wide test settings.

The derivation cache (derive/cache.py) is pointed at a folder of this test session, so
the suite starts from an empty cache (what it proves does not depend on what a developer
generated before) and leaves no entries in the work tree. Within the session, every
`generate`/`check` after the first reuses the derivations of the jobs it shares with
earlier ones; a test that proves something about derivation itself (determinism across
hash seeds and -j) passes --no-cache. With pytest-xdist the workers share one cache.
SLAMJAC_TEST_CACHE_DIR names that folder instead of one in the session's temporary
folder; it must be new or empty (.ci/run: a fresh folder, which its `slamjac check` then
reads, so that check costs no second derivation of what this session derived from
scratch).

Several tests need one full `generate` (the `full_generation` fixture); with
--full-generation-first (scripts/test.sh) it is made before the first test.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session", autouse=True)
def _session_derivation_cache(tmp_path_factory):
    # Under pytest-xdist (scripts/test.sh: -n, one worker per CPU) the workers share one
    # cache in their temporary folders' parent (entries are written atomically).
    folder = _cache_folder(_session_folder(tmp_path_factory))
    old = os.environ.get("SLAMJAC_CACHE_DIR")
    os.environ["SLAMJAC_CACHE_DIR"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("SLAMJAC_CACHE_DIR", None)
    else:
        os.environ["SLAMJAC_CACHE_DIR"] = old


def _session_folder(tmp_path_factory):
    """A folder of this test session that every xdist worker sees (their temporary
    folders' common parent), or this process's own when there are no workers."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return tmp_path_factory.getbasetemp().parent
    return tmp_path_factory.getbasetemp()


def _cache_folder(root):
    """The session's derivation cache (made if missing): $SLAMJAC_TEST_CACHE_DIR when set,
    else root/derivation-cache (root: the session folder every xdist worker sees)."""
    folder = Path(os.environ.get("SLAMJAC_TEST_CACHE_DIR") or root / "derivation-cache")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _run_full_generation(root):
    """Run the session's one full `generate` (PYTHONHASHSEED 0, the default -j) into
    root/full-generation/generated, with the session's derivation cache, and record its
    exit status and output in root/full-generation.json. Does nothing if that record exists."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    result = root / "full-generation.json"
    if result.exists():
        return
    repo = Path(__file__).resolve().parents[1]
    out = root / "full-generation" / "generated"
    out.parent.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONHASHSEED="0", SLAMJAC_CACHE_DIR=str(_cache_folder(root)))
    env["PYTHONPATH"] = str(repo) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    # a safety net only: a full run from scratch takes 45–110 s on this kind of machine
    proc = subprocess.run([sys.executable, "-m", "derive", "generate", "--out", str(out)],
                          cwd=repo, env=env, capture_output=True, text=True, timeout=3600)
    result.write_text(json.dumps([proc.args, proc.returncode, proc.stdout, proc.stderr]),
                      encoding="utf-8")


def pytest_addoption(parser):
    parser.addoption(
        "--full-generation-first", action="store_true",
        help="run the session's full `generate` once before any test starts (with -n, in "
             "the controlling process, before the workers). scripts/test.sh passes it: the "
             "whole suite needs that run, and made first it uses every CPU while no worker "
             "waits for it; a partial run leaves it to the first test that needs it")


def pytest_sessionstart(session):
    # Under xdist this hook runs in the controller before its own (trylast) one starts the
    # workers, whose temporary folders it then places inside this basetemp.
    if session.config.getoption("full_generation_first") and not os.environ.get("PYTEST_XDIST_WORKER"):
        root = session.config._tmp_path_factory.getbasetemp()
        _cache_folder(root)
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        if reporter is not None:
            reporter.write_line("the session's full generation first (--full-generation-first) …")
        _run_full_generation(root)


@pytest.fixture(scope="session")
def full_generation(_session_derivation_cache, tmp_path_factory):
    """(output folder, CompletedProcess) of the session's one full `generate`
    (_run_full_generation). Made before the session with --full-generation-first;
    otherwise by the first worker that asks, under a file lock, while the others wait for
    it. It fills the session's derivation cache, so every later full run of the session
    takes its jobs from there."""
    import fcntl
    import json
    import subprocess

    root = _session_folder(tmp_path_factory)
    with open(root / "full-generation.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        _run_full_generation(root)
        args, rc, stdout, stderr = json.loads((root / "full-generation.json").read_text(encoding="utf-8"))
    return root / "full-generation" / "generated", subprocess.CompletedProcess(args, rc, stdout, stderr)


# Files scheduled family by family under `--dist loadfile` (scripts/test.sh): each of
# their test ids starts with a family's name ("test_verdict[imu-imu.eq150]"), and the tests
# of one family go to one worker as a unit, as a file's do. So the families' audits spread
# over the workers, and each family is audited once in the session.
BY_FAMILY = ("py_tests/test_audit_families.py",)


@pytest.hookimpl(optionalhook=True)          # (xdist may be absent or disabled)
def pytest_xdist_make_scheduler(config, log):
    if config.getvalue("dist") != "loadfile":
        return None
    import re

    from xdist.scheduler import LoadFileScheduling

    class FamilyScheduling(LoadFileScheduling):
        def _split_scope(self, nodeid):
            file, _, rest = nodeid.partition("::")
            if file in BY_FAMILY and "[" in rest:
                family = re.match(r"\w*", rest.split("[", 1)[1]).group(0)
                return f"{file}::{family}"
            return super()._split_scope(nodeid)

    return FamilyScheduling(config, log)


# --- the wheel and a venv with it (test_packaging.py, test_own_error_terms.py) ----------
# Session-wide: building the wheel and the venv takes a while, and both test files use
# the same ones.

@pytest.fixture(scope="session")
def wheel(tmp_path_factory) -> Path:
    """The wheel of a copy of the repository (the top-level files, derive/, templates/ and
    generated/; the copy keeps pip's build files out of this checkout), built offline:
    --no-build-isolation and --no-index use the installed setuptools, without the network."""
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build*", ".git", "out")
    source.mkdir()
    for path in _REPO.iterdir():
        if path.is_file():
            shutil.copy(path, source)
    for name in ("derive", "templates", "generated"):
        shutil.copytree(_REPO / name, source / name, ignore=ignore)
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                             "--no-build-isolation", "--no-index", "--disable-pip-version-check",
                             "--wheel-dir", str(root / "dist"), str(source)],
                            capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, f"building the wheel failed:\n{result.stdout}\n{result.stderr}"
    (built,) = (root / "dist").glob("slamjac-*.whl")
    return built


GENERATOR_NEEDS = ("sympy", "mpmath", "jinja2", "markupsafe", "numpy")


@pytest.fixture(scope="session")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed (offline: pip of this interpreter installs into
    it). Its dependencies are this environment's, put on its path by a .pth file that names
    the folders holding them (a plain path: no .pth file of theirs runs, so an editable
    install of this checkout is not seen)."""
    venv = tmp_path_factory.mktemp("venv") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=1200)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True, timeout=60).stdout.strip())
    needs = sorted({str(Path(importlib.import_module(m).__file__).resolve().parents[1]) for m in GENERATOR_NEEDS})
    (site / "generator_needs.pth").write_text("\n".join(needs) + "\n", encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
                             "--no-deps", "--no-index", "--disable-pip-version-check", str(wheel)],
                            capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, f"installing the wheel into a venv failed:\n{result.stdout}\n{result.stderr}"
    return venv
