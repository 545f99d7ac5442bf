"""Session-wide test settings.

The derivation cache (derive/cache.py) is pointed at a folder of this test session, so
the suite starts from an empty cache (what it proves does not depend on what a developer
generated before) and leaves no entries in the work tree. Within the session, every
`generate`/`check` after the first reuses the derivations of the jobs it shares with
earlier ones; a test that proves something about derivation itself (determinism across
hash seeds and -j) passes --no-cache. With pytest-xdist the workers share one cache.
"""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _session_derivation_cache(tmp_path_factory):
    # Under pytest-xdist (scripts/test.sh: -n, one worker per CPU) the workers' temporary
    # folders share a parent: they share one cache there (entries are written atomically).
    if os.environ.get("PYTEST_XDIST_WORKER"):
        folder = tmp_path_factory.getbasetemp().parent / "derivation-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("derivation-cache")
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


@pytest.fixture(scope="session")
def full_generation(_session_derivation_cache, tmp_path_factory):
    """(output folder, CompletedProcess) of the session's one full `generate` (PYTHONHASHSEED
    0, the default -j), run by the first worker that asks, under a file lock; the others
    wait for it and read its result. It fills the session's derivation cache, so every
    later full run of the session takes its jobs from there."""
    import fcntl
    import json
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    root = _session_folder(tmp_path_factory)
    out, result = root / "full-generation" / "generated", root / "full-generation.json"
    env = dict(os.environ, PYTHONHASHSEED="0")
    env["PYTHONPATH"] = str(repo) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with open(root / "full-generation.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not result.exists():
            out.parent.mkdir(exist_ok=True)
            # a safety net only: a full run from scratch takes 45–110 s on this kind of machine
            proc = subprocess.run([sys.executable, "-m", "derive", "generate", "--out", str(out)],
                                  cwd=repo, env=env, capture_output=True, text=True, timeout=3600)
            result.write_text(json.dumps([proc.args, proc.returncode, proc.stdout, proc.stderr]),
                              encoding="utf-8")
        args, rc, stdout, stderr = json.loads(result.read_text(encoding="utf-8"))
    return out, subprocess.CompletedProcess(args, rc, stdout, stderr)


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
