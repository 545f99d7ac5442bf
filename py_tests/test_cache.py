"""The derivation cache (derive/cache.py): every component of a job's key invalidates it,
nothing else does, and output from the cache is byte-identical to output derived afresh."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from derive import cache
from derive import pipeline

REPO = Path(__file__).resolve().parents[1]
SMALL = "quaternion"          # the smallest family: one kernel, a few seconds


@pytest.fixture
def tree(tmp_path):
    """A copy of derive/ and templates/ to edit."""
    shutil.copytree(REPO / "derive", tmp_path / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "templates", tmp_path / "templates")
    return tmp_path


def _key(tree, job=("family", SMALL), with_audit=True, versions=b"v"):
    return cache.job_key(job, with_audit, pipeline.job_modules(job, with_audit),
                         tree / "templates", root=tree / "derive", versions=versions)


def _append(path: Path, text="\n# an edit\n"):
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(text)


@pytest.mark.parametrize("edited", [
    f"derive/errors/{SMALL}.py",          # the family's kernel definitions
    f"derive/notes/{SMALL}.py",           # its transcription (the job audits it)
    "derive/lie.py",                      # a shared module its kernels import
    "derive/kernel.py",                   # the derivation
    "derive/codegen/ir/passes.py",        # the code generator
    "derive/audit.py",                    # the audit engine
    "derive/errors/__init__.py",          # family discovery
    "templates/cpp/kernel.h.j2",          # a template
    "templates/python/family.py.j2",
])
def test_editing_a_source_the_job_depends_on_changes_its_key(tree, edited):
    before = _key(tree)
    _append(tree / edited)
    assert _key(tree) != before, edited


def test_a_new_template_file_changes_the_key(tree):
    before = _key(tree)
    (tree / "templates" / "cpp" / "new.h.j2").write_text("{{ x }}\n", encoding="utf-8")
    assert _key(tree) != before


@pytest.mark.parametrize("edited", ["derive/errors/imu.py", "derive/notes/line.py",
                                    "derive/errors/relative_pose.py"])
def test_editing_another_family_leaves_the_key_alone(tree, edited):
    # so an edit to one family re-derives that family only
    before = _key(tree)
    _append(tree / edited)
    assert _key(tree) == before, edited


def test_versions_and_options_are_part_of_the_key(tree):
    base = _key(tree)
    assert _key(tree, versions=b"sympy 1.13") != base              # SymPy / Jinja2 / Python
    assert _key(tree, with_audit=False) != base                     # a partial run audits not
    assert _key(tree, job=("family", "line")) != base
    parts = {_key(tree, job=("audit", "imu", k)) for k in range(2)}
    assert len(parts) == 2                                          # each audit slice its own


def test_the_default_versions_name_sympy_and_jinja2():
    import jinja2
    import sympy
    text = cache._versions().decode()
    assert f"sympy {sympy.__version__}" in text and f"jinja2 {jinja2.__version__}" in text


def test_module_closure_follows_imports_only():
    files = {p.relative_to(REPO / "derive").as_posix()
             for p in cache.module_closure(pipeline.job_modules(("family", SMALL), True))}
    assert {f"errors/{SMALL}.py", f"notes/{SMALL}.py", "lie.py", "kernel.py", "audit/__init__.py",
            "audit/symbolic.py", "audit/verdict.py", "audit/lines.py", "audit/describe.py",
            "codegen/ir/__init__.py",
            "codegen/ir/passes.py", "codegen/render.py", "series.py", "pipeline.py", "output.py",
            "strategy.py"} <= files
    others = {f"errors/{f}.py" for f in ("imu", "line", "relative_pose")}
    assert not files & others, files & others


def _generate(out, cache_dir, *extra):
    env = dict(os.environ, SLAMJAC_CACHE_DIR=str(cache_dir))
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.run([sys.executable, "-m", "derive", "generate", "--only", SMALL, "-j", "1",
                           "--out", str(out), *extra], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc


def _files(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def test_cached_and_uncached_output_are_byte_identical(tmp_path):
    store = tmp_path / "cache"
    first = _generate(tmp_path / "miss", store)
    assert "from the cache" not in first.stderr
    assert list(store.rglob("*.pickle")), "nothing was cached"
    second = _generate(tmp_path / "hit", store)
    assert f"{SMALL}: 1 kernels from the cache" in second.stderr, second.stderr
    fresh = _generate(tmp_path / "fresh", tmp_path / "unused", "--no-cache")
    assert "from the cache" not in fresh.stderr
    assert not (tmp_path / "unused").exists(), "--no-cache wrote a cache"
    a, b, c = (_files(tmp_path / d) for d in ("miss", "hit", "fresh"))
    assert a and a == b == c
    # and the family's own files equal the committed ones (the index files and the marker
    # of a new folder list this family only)
    committed = _files(REPO / "generated")
    own = {k: v for k, v in a.items() if f"/{SMALL}" in k}
    assert own and {k: committed[k] for k in own} == own


def test_an_unreadable_entry_is_a_miss(tmp_path):
    store = cache.JobCache(tmp_path)
    store.put("ab" * 32, {"x": 1})
    assert store.get("ab" * 32) == {"x": 1}
    path = next(tmp_path.rglob("*.pickle"))
    path.write_bytes(path.read_bytes()[:5])          # truncated
    assert store.get("ab" * 32) is None
    assert (store.hits, store.misses) == (1, 1)


def test_an_unwritable_cache_only_costs_time(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder\n", encoding="utf-8")
    store = cache.JobCache(blocker / "sub")
    store.put("cd" * 32, 1)                          # no exception
    assert store.get("cd" * 32) is None
    assert blocker.read_text(encoding="utf-8") == "not a folder\n"


def test_an_entry_written_by_the_installed_package_is_read_by_the_checkout(tmp_path, monkeypatch):
    # Installed, the package is `slamjac`; in a checkout, `derive`; same files, same keys.
    # An entry whose classes the installed package pickled (as slamjac.cache.JobCache, made
    # here by aliasing the module under that name while pickling) loads in the checkout.
    import pickle
    written = cache.JobCache(Path("/nowhere"))
    written.hits = 7
    for name in ("slamjac", "slamjac.cache"):
        monkeypatch.setitem(sys.modules, name, cache)
    monkeypatch.setattr(cache.JobCache, "__module__", "slamjac.cache")
    data = pickle.dumps(written)
    monkeypatch.undo()
    assert b"slamjac.cache" in data and cache._OWN_ROOT == "derive"
    for name in ("slamjac", "slamjac.cache"):         # as where only the checkout is importable
        monkeypatch.setitem(sys.modules, name, None)
    key = "ef" * 32
    path = tmp_path / key[:2] / f"{key}.pickle"
    path.parent.mkdir()
    path.write_bytes(data)
    with pytest.raises(ModuleNotFoundError):
        pickle.loads(data)                            # what a plain unpickler does
    read = cache.JobCache(tmp_path).get(key)
    assert type(read) is cache.JobCache and read.hits == 7
