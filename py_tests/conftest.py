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
