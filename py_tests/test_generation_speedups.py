"""The shortcuts that make a generation cheaper give what the long way gives: the audit's
length test of a printed line (audit/describe.py), the memoised CSE pre-optimisations
(codegen/ir/lowering.py), the SymPy cache size, collector thresholds and remembered free
symbols a deriving command sets (cli.py), the schedule's estimate (pipeline.py) and the
per-process template environment (codegen/render.py).
Byte-identical output of a whole generation is the CI check's job (`slamjac check`)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import sympy as sp

from derive import cli
from derive.audit.describe import _PRINTED_TEXT_MAX, _printed_text, _surely_longer
from derive.codegen.ir.lowering import cse_optimizations

REPO = Path(__file__).resolve().parents[1]
x = sp.symbols("x0:150", real=True)
longer_named = sp.symbols("alpha_long0:12", real=True)


def _sums_and_products():
    """Expressions whose printed length crosses _PRINTED_TEXT_MAX in small steps."""
    out = []
    for k in range(1, 150, 8):
        out.append([sp.Add(*x[:k])])
        out.append([sp.Mul(*x[:k]) / (1 + x[0])])
        out.append([sp.sqrt(sp.Add(*x[:k // 2 + 1])), sp.Piecewise((x[0], x[1] > 0), (-sp.Add(*x[:k]), True))])
    for k in range(1, 12, 2):
        out.append([sp.Add(*longer_named[:k]) * sp.Add(*x[:12 * k])])
    return out


def test_surely_longer_is_a_lower_bound_and_not_vacuous():
    cases = [(exprs, len(str(exprs))) for exprs in _sums_and_products()]
    for limit in (10, 100, _PRINTED_TEXT_MAX):
        decided = 0
        for exprs, length in cases:
            if _surely_longer(exprs, limit):
                decided += 1
                assert length > limit, (limit, exprs)
        assert decided >= 10      # it does decide, for expressions well past the limit


def _formula():
    """What _printed_text reads of a HandFormula."""
    return SimpleNamespace(printed_text="", notes_name="M")


@pytest.mark.parametrize("k", [1, 5, 30, 60, 149])
def test_printed_text_as_printing_it_gives(k):
    M = sp.Matrix([[sp.Add(*x[:k]), x[0]], [x[1] * x[2], sp.Mul(*x[:k])]])
    text = str(M.tolist())
    expected = (text if len(text) <= _PRINTED_TEXT_MAX
                else "M (2×2), as printed (entries: see `entries` and AUDIT.md)")
    assert _printed_text(_formula(), M) == expected


def test_memoised_basic_cse_gives_sympys_basic_cse():
    exprs = [(x[0] + x[1]) * (x[2] - x[3]) - x[4] * (x[0] + x[1]),
             -(x[2] - x[3]) / (x[0] + x[1]) + sp.sin(x[0] - x[1]),
             x[5] * x[6] - x[5] * x[7] + (x[0] + x[1]) ** 2]
    ours = cse_optimizations("basic")
    first = sp.cse(exprs, optimizations=ours, order="canonical")
    again = sp.cse(exprs, optimizations=ours, order="canonical")     # from the memo
    assert first == again == sp.cse(exprs, optimizations="basic", order="canonical")
    assert any(pre.cache_info().hits for pre, _ in ours)
    assert cse_optimizations(None) is None


def _cache_size_in_fresh_process(env):
    code = ("import os, sys; from derive import cli; cli._prepare_to_derive(); "
            "import gc, sympy.core.cache as c; "
            "print(c.SYMPY_CACHE_SIZE, 'SYMPY_CACHE_SIZE' in os.environ, gc.get_threshold() == cli.GC_THRESHOLD)")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True,
                            text=True, timeout=300, check=True)
    return result.stdout.split()


def test_a_deriving_command_imports_sympy_with_a_large_cache():
    env = {k: v for k, v in os.environ.items() if k != "SYMPY_CACHE_SIZE"}
    assert _cache_size_in_fresh_process(env) == [str(cli.SYMPY_CACHE_SIZE), "False", "True"]
    # the user's own setting wins
    assert _cache_size_in_fresh_process({**env, "SYMPY_CACHE_SIZE": "123"}) == ["123", "True", "True"]


def test_the_schedule_starts_unestimated_jobs_then_the_longest_estimated():
    # Every estimate names a job of a full run (a misspelt key would fall back silently).
    # A job without one (a family just added: docs/adding-a-family.md promises no edit
    # outside its own files) is handed out first; the estimated ones follow, longest first.
    from derive import pipeline
    work = pipeline.job_list(pipeline.select_families(None), True)
    assert set(pipeline.EXPECTED_SECONDS) <= {job[:2] for job in work}
    order = pipeline.schedule(work)
    assert sorted(order) == sorted(work)
    known = [job[:2] in pipeline.EXPECTED_SECONDS for job in order]
    assert known == sorted(known), "a job without an estimate is handed out after one with"
    seconds = [pipeline.EXPECTED_SECONDS[job[:2]] / (pipeline.audit_parts(job[1]) if job[0] == "audit" else 1)
               for job in order if job[:2] in pipeline.EXPECTED_SECONDS]
    assert seconds == sorted(seconds, reverse=True)


def test_a_job_without_an_estimate_is_scheduled_first(monkeypatch):
    from derive import pipeline
    work = pipeline.job_list(pipeline.select_families(None), True)
    dropped = ("family", "line")
    monkeypatch.delitem(pipeline.EXPECTED_SECONDS, dropped)
    order = pipeline.schedule(work)
    assert order[0][:2] == dropped and sorted(order) == sorted(work)


def test_the_cached_template_environment_rereads_an_edited_template(tmp_path, monkeypatch):
    from derive.codegen import render
    (tmp_path / "t.j2").write_text("one {{ cpp_namespace }}\n", encoding="utf-8")
    monkeypatch.setenv("SLAMJAC_TEMPLATES", str(tmp_path))
    assert render.render_extra("t.j2") == "one slamjac\n"
    assert render.template_environment() is render.template_environment()
    (tmp_path / "t.j2").write_text("two\n", encoding="utf-8")
    os.utime(tmp_path / "t.j2", (1e9, 2e9))        # a new mtime, whatever the clock's resolution
    assert render.render_extra("t.j2") == "two\n"


_FREE_SYMBOLS_CHECK = r"""
import sympy as sp
from derive import cli
cli._prepare_to_derive()
cli._prepare_to_derive()                       # idempotent: one layer of memo
fget = sp.Basic.__dict__["free_symbols"].fget
assert fget._slamjac_memoised
x, y, z = sp.symbols("x y z", real=True)
f = sp.Function("f")
exprs = [x + y * z, sp.sin(x) * sp.exp(y) + 1, f(x, z) ** 2, sp.Matrix([[x, y], [z, 1]]).as_immutable(),
         sp.Piecewise((x, y > 0), (z, True)), sp.Integer(3), (x + y) * (x + y) + sp.sqrt(x * z)]
for e in exprs:
    walked = {a for a in sp.preorder_traversal(e) if isinstance(a, sp.Symbol)}
    for _ in range(2):                         # the first call computes, the second remembers
        got = e.free_symbols
        assert got == walked, (e, got, walked)
        got.add(sp.Symbol("intruder"))         # a caller's copy: changing it changes nothing
print("ok")
"""


def test_a_deriving_command_remembers_free_symbols_and_hands_out_copies():
    # in a fresh process: the memo is process-wide (SymPy's Basic), as the command sets it
    proc = subprocess.run([sys.executable, "-c", _FREE_SYMBOLS_CHECK], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr
