"""The audit of every family's hand formulas, pinned: each verdict with why, the entries and
explanations a finding must give, and proof that a broken transcription flips a verdict.

Driven by the pin tables of py_tests/families/<family>.py (their format:
py_tests/audit_pins.py), for every family that has hand formulas (derive/notes/<family>.py).
Every test's id starts with its family; under pytest-xdist's --dist loadfile,
py_tests/conftest.py schedules this file family by family, so the families' audits run on
different workers, each once.

Also here: the contract of the committed generated/audit.json, and the report's rendering
(JSON, Markdown, table, hash-seed independence) on one family audited now.

Run: pytest py_tests/test_audit_families.py [-k imu]
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive import audit, pipeline
from derive.notes import all_formulas, families

from . import audit_pins as P

ROOT = Path(__file__).resolve().parents[1]
AUDITED = list(families())                  # the notes' order

FINDING_KEYS = {"id", "equation", "section", "quantity", "verdict", "entries", "explanation", "evidence",
                "lines", "final_line_correct", "fix"}
LINE_KEYS = {"index", "expression", "verdict", "max_abs_diff", "explanation", "final"}
ENTRY_KEYS = {"index", "notes", "derived", "max_abs_diff"}
EVIDENCE_KEYS = {"symbolic_zero", "samples", "max_abs_diff"}


def pins(family):
    """The family's py_tests/families module (its pin tables), or None."""
    try:
        return importlib.import_module(f"{__package__}.families.{family}")
    except ModuleNotFoundError:
        return None


def _table(family, name, default=()):
    return getattr(pins(family), name, default) if pins(family) else default


FRESH = [f for f in AUDITED if not _table(f, "AUDIT_FROM_COMMITTED", None)]
# the family whose report the rendering tests render (audited now, first in the notes)
FORMAT_FAMILY = FRESH[0] if FRESH else None


@dataclasses.dataclass
class Audited:
    findings: dict           # {id: finding}
    points: dict             # the audit's sample points of the family
    report: object = None    # the merged report (FORMAT_FAMILY only)


@functools.cache
def audited(family) -> Audited:
    """The family's findings: this session's audit (once per process), or the committed ones.

    This session's audit is the one its full generation made (conftest.py), read from the
    session's derivation cache, which starts empty (so it was computed from scratch in this
    session; pipeline.family_audit runs the same jobs when they are not there yet).
    test_json_is_deterministic and test_output_does_not_depend_on_the_hash_seed audit
    FORMAT_FAMILY again, in this process and in another."""
    notes = families()[family]
    points = notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)
    if family not in FRESH:
        data = json.loads((ROOT / "generated" / "audit.json").read_text(encoding="utf-8"))
        return Audited({f["id"]: f for f in data["findings"] if f["id"].startswith(family + ".")}, points)
    report = audit.merge_audits(pipeline.family_audit(family))
    return Audited({f["id"]: f for f in report["findings"]}, points,
                   report if family == FORMAT_FAMILY else None)


def _formula(family, equation):
    return next(f for f in families()[family].FORMULAS if f.equation == equation)


def _cases(name, make):
    """[(id, value)] over the audited families: make(family) gives (suffix, value) pairs."""
    out = []
    for family in AUDITED:
        for suffix, value in make(family):
            out.append((f"{family}{suffix}", (family, *value) if isinstance(value, tuple) else (family, value)))
    return out


def _checks(family):
    module = pins(family)
    if module is None:
        return []
    return [(f"-{n}", (fn,)) for n, fn in vars(module).items() if n.startswith("audit_") and callable(fn)]


CASES = {
    "family": lambda f: [("", ())],
    "pin": lambda f: [(f"-{fid}", (fid, verdict, why)) for fid, verdict, why in _table(f, "AUDIT_PINS")],
    "listed": lambda f: [(f"-{fid}", (fid, tuple(map(tuple, idx))))
                         for fid, idx in sorted(_table(f, "AUDIT_ENTRIES", {}).items())],
    "explained": lambda f: [(f"-{fid}", (fid, phrases))
                            for fid, phrases in sorted(_table(f, "AUDIT_EXPLAINS", {}).items())],
    "mutation": lambda f: [(f"-eq{m[0]}-{list(m[1])}", (m[0], m[1], m[2] if len(m) > 2 else None))
                           for m in _table(f, "AUDIT_MUTATIONS")],
    "unread": lambda f: [(f"-eq{eq}", (eq, symbol)) for eq, symbol in _table(f, "AUDIT_UNREAD")],
    "check": _checks,
}


def pytest_generate_tests(metafunc):
    # one argument per test, a tuple starting with the family; its id starts with the
    # family's name (py_tests/conftest.py schedules by it)
    for name, make in CASES.items():
        if name in metafunc.fixturenames:
            cases = _cases(name, make)
            metafunc.parametrize(name, [v for _, v in cases], ids=[i for i, _ in cases])


# --- every family is pinned -------------------------------------------------------------
def test_every_audited_family_has_pins():
    missing = [f for f in AUDITED if not _table(f, "AUDIT_PINS")]
    assert not missing, f"no AUDIT_PINS in py_tests/families/ for {missing} (see py_tests/audit_pins.py)"


def test_families_are_in_the_notes_order():
    def key(family):
        return tuple(int(p) for p in families()[family].SECTION.split("."))
    assert AUDITED == sorted(AUDITED, key=key)


def test_verdict(pin):
    family, fid, verdict, why = pin
    assert audited(family).findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned_in_the_notes_order(family):
    (family,) = family
    ids = [p[0] for p in _table(family, "AUDIT_PINS")]
    assert [f.id for f in all_formulas() if f.family == family] == ids
    assert sorted(audited(family).findings) == sorted(ids)


def _final_comparison(f) -> str:
    """The verdict of the final line's comparison, which the finding's entries and evidence
    describe ("" when a reading against the notes or a misprint changed it)."""
    final = next(l for l in f["lines"] if l["final"])
    return "" if "; but " in final["explanation"] else final["verdict"]


def test_findings_carry_the_evidence_of_their_verdict(family):
    (family,) = family
    numeric_only = {f.id for f in families()[family].FORMULAS if f.numeric_only}
    for fid, f in audited(family).findings.items():
        ev = f["evidence"]
        verdict = _final_comparison(f)
        if verdict == "correct":
            assert f["entries"] == [] and ev["max_abs_diff"] == 0, fid
            if fid in numeric_only:
                assert ev["symbolic_zero"] is None and "Numeric evidence only" in f["explanation"], fid
            else:
                assert ev["symbolic_zero"] is True, fid
        elif verdict in ("typo", "inconsistent", "convention"):
            assert ev["symbolic_zero"] is False and ev["max_abs_diff"] > 1e-3 and f["entries"], fid
        elif verdict == "dimension":
            assert ev["max_abs_diff"] is not None and ev["symbolic_zero"] is not None, fid


def test_listed_entries(listed):
    family, fid, expected = listed
    assert P.indices(audited(family).findings[fid]) == [list(i) for i in expected]


def test_explanation(explained):
    family, fid, phrases = explained
    text = audited(family).findings[fid]["explanation"]
    for phrase in phrases:
        assert phrase in text, (fid, phrase)


def test_a_broken_transcription_is_caught(mutation):
    # One changed entry must be a typo naming it (alone, unless the pin says why not);
    # a formula judged on numbers alone is checked at its own, larger set of points.
    family, equation, index, others = mutation
    notes = families()[family]
    formula = _formula(family, equation)
    broken = P.with_entry(formula, index, getattr(pins(family), "AUDIT_MUTATE", P.flip))
    points = (audit._numeric_only_points(notes.CONTEXT, broken, audit.SEED) if formula.numeric_only
              else audited(family).points)
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "typo", finding["explanation"]
    wrong = P.indices(finding)
    assert list(index) in wrong and (others is not None or wrong == [list(index)]), wrong
    assert finding["evidence"]["symbolic_zero"] is (None if formula.numeric_only else False)


def test_an_unread_symbol_is_unverifiable(unread):
    # Without its interpretations (the printed symbols declared undefined; undeclared, they
    # are a transcription error) the formula has symbols the notes never define.
    family, equation, symbol = unread
    formula = _formula(family, equation)
    formula = dataclasses.replace(formula, interpretations=(),
                                  undefined=tuple(i.printed for i in formula.interpretations))
    finding, _ = audit.audit_formula(formula, families()[family].CONTEXT, audited(family).points)
    final = next(l for l in finding["lines"] if l["final"])    # another line may be worse
    assert final["verdict"] == "unverifiable" and symbol in finding["explanation"]


def test_family_check(check):
    family, fn = check
    available = {"findings": lambda: audited(family).findings, "points": lambda: audited(family).points,
                 "notes": lambda: families()[family], "formula": lambda: functools.partial(_formula, family)}
    fn(**{name: available[name]() for name in inspect.signature(fn).parameters})


# --- the contract of audit.json (every family's findings, as shipped) ------------------
@pytest.fixture(scope="module")
def committed():
    """generated/audit.json: what the contract tests check is the shipped file (test_cli.py
    and CI's `check --no-cache` prove it is a fresh audit)."""
    return json.loads((ROOT / "generated" / "audit.json").read_text(encoding="utf-8"))


def test_findings_have_the_contract_fields(committed):
    assert committed["source"] == "Notes on Various Errors and Jacobian Derivations for SLAM"
    assert {f["id"].split(".")[0] for f in committed["findings"]} == set(families())
    for f in committed["findings"]:
        assert set(f) == FINDING_KEYS, f["id"]
        assert f["verdict"] in audit.VERDICTS
        family = f["id"].split(".")[0]
        assert family in families() and f["id"] == f"{family}.eq{f['equation']}"
        assert isinstance(f["explanation"], str) and f["explanation"]
        assert set(f["evidence"]) == EVIDENCE_KEYS
        assert f["evidence"]["samples"] >= 20
        for e in f["entries"]:
            assert set(e) == ENTRY_KEYS
            assert len(e["index"]) == 2 and all(isinstance(i, int) and i >= 0 for i in e["index"])
        lines = f["lines"]
        assert lines and all(set(l) == LINE_KEYS and l["verdict"] in audit.VERDICTS for l in lines), f["id"]
        assert [l["index"] for l in lines] == sorted({l["index"] for l in lines}), f["id"]
        assert all(isinstance(l["index"], int) and l["index"] >= 1 for l in lines), f["id"]
        assert all(l["expression"] and l["explanation"] for l in lines), f["id"]
        assert sum(l["final"] for l in lines) == 1, f["id"]
        assert f["verdict"] == audit.worst(l["verdict"] for l in lines), f["id"]
        final = next(l for l in lines if l["final"])
        assert f["final_line_correct"] is (final["verdict"] == "correct"), f["id"]
        assert bool(f["fix"]) is (f["verdict"] != "correct"), f["id"]


# What an explanation says of a printed line that is wrong, garbled, zero or read against the
# notes' own definitions (issue 19, point 2). "not compared" alone also names what the audit
# leaves out (e.g. eq 153's integral limits); a line left out was "it is not compared".
CALLED_WRONG = ("garbled", "identically zero", "it is not compared", "line is not compared",
                "against the nomenclature", "against eq", "against the notes", "read against",
                "as printed it", "misprint", "cannot be formed", "illegible", "is wrong", "are wrong")


def called_wrong(findings) -> list[tuple[str, str, str]]:
    """(finding id, where, phrase) for every `correct` finding or line whose explanation
    uses a phrase of CALLED_WRONG."""
    out = []
    for f in findings:
        texts = [("finding", f["verdict"], f["explanation"])] + [
            (f"line {l['index']}", l["verdict"], l["explanation"]) for l in f["lines"]]
        out += [(f["id"], where, w) for where, verdict, text in texts if verdict == "correct"
                for w in CALLED_WRONG if w in text.lower()]
    return out


def test_no_line_called_wrong_is_correct(committed):
    # issue 19's done-when: a finding or line whose explanation calls a printed line wrong,
    # garbled, not compared or read against the nomenclature is not `correct`
    assert not called_wrong(committed["findings"])


def test_a_line_called_wrong_but_correct_is_found(committed):
    # the check itself, on a copy of one correct finding whose line says it is read against
    # the nomenclature while keeping its verdict
    f = next(f for f in committed["findings"] if f["verdict"] == "correct" and len(f["lines"]) > 1)
    bad = json.loads(json.dumps(f))
    bad["lines"][0]["explanation"] += " It holds only with X read as Y, against the nomenclature's X."
    assert called_wrong([bad]) == [(f["id"], f"line {bad['lines'][0]['index']}", "against the nomenclature")]
    assert called_wrong([f]) == []


def test_committed_findings_carry_both_kinds_of_evidence(committed):
    for f in committed["findings"]:
        ev = f["evidence"]
        verdict = _final_comparison(f)
        if verdict == "correct":
            # symbolically zero, or a formula declared numeric-only (its explanation says so)
            assert f["entries"] == [], f["id"]
            assert ev["symbolic_zero"] is True or "Numeric evidence only" in f["explanation"], f["id"]
            continue
        if verdict in ("", "unverifiable") and "are not defined in the notes" in f["explanation"]:
            continue                  # nothing to evaluate: the explanation names what is missing
        if not verdict:
            continue                  # a reading or misprint decided the final line
        assert ev["max_abs_diff"] is not None, f["id"]
        assert ev["symbolic_zero"] is not None or "could not simplify" in f["explanation"], f["id"]
        if verdict in ("typo", "convention", "inconsistent"):
            assert ev["symbolic_zero"] is False and ev["max_abs_diff"] > 0 and f["entries"], f["id"]


# --- the report's rendering, on FORMAT_FAMILY audited now ------------------------------
# (parametrised by that family only: their ids start with it, so they run where its audit is)
@pytest.fixture(params=[FORMAT_FAMILY] if FORMAT_FAMILY else [], ids=str)
def report(request):
    return audited(request.param).report


def _audit_now(family):
    return audit.merge_audits([audit.audit_family(family)])


def test_json_is_deterministic(report):
    first = audit.render_json(report)
    assert first.endswith("\n") and json.loads(first)["findings"]
    assert audit.render_json(_audit_now(FORMAT_FAMILY)) == first


def test_output_does_not_depend_on_the_hash_seed(report):
    # this family (every family: test_cli.py's full run under seed 0 against the committed
    # files, made under a random seed)
    code = ("from derive import audit; import sys; "
            f"r = audit.merge_audits([audit.audit_family({FORMAT_FAMILY!r})]); "
            "sys.stdout.write(audit.render_json(r) + '\\0' + "
            "'\\0'.join(audit.render_markdown_files(r).values()))")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, check=True, timeout=3600).stdout
    assert out == audit.render_json(report) + "\0" + "\0".join(audit.render_markdown_files(report).values())


def test_markdown_has_the_table_and_a_section_per_problem(report):
    files = audit.render_markdown_files(report)
    md, page = files[Path("AUDIT.md")], files[Path(f"audit/{FORMAT_FAMILY}.md")]
    assert set(files) == {Path("AUDIT.md"), Path(f"audit/{FORMAT_FAMILY}.md")}
    assert "| id | eq | quantity | verdict | explanation |" in md
    for f in report["findings"]:
        assert f"| {f['id']} |" in md or f"| [{f['id']}](audit/{FORMAT_FAMILY}.md#" in md
        heading = f"## {f['id']} —"
        assert (heading in page) == (f["verdict"] != "correct"), f["id"]
        assert heading not in md
    assert "$$" in page and md.endswith("\n") and audit.render_markdown_files(report) == files


def test_table_lists_every_finding(report):
    table = audit.render_table(report)
    for f in report["findings"]:
        assert f["id"] in table and f["verdict"] in table


PROSE_KEYS = {"id", "kind", "section", "says", "explanation", "fix"}


def test_prose_findings_are_apart_from_the_equations(committed):
    prose = committed["prose"]
    assert prose, "the notes' prose misstatements (PROSE in derive/notes/<family>.py)"
    ids = [p["id"] for p in prose]
    assert len(set(ids)) == len(ids)
    equations = {f["id"] for f in committed["findings"]}
    for p in prose:
        assert set(p) == PROSE_KEYS and p["kind"] == "prose", p
        family, kind, _ = p["id"].split(".", 2)
        assert family in families() and kind == "prose" and p["id"] not in equations
        assert all(isinstance(p[k], str) and p[k] for k in PROSE_KEYS)


# --- AUDIT.md and `slamjac audit` as shipped ----------------------------------------------
@pytest.fixture(scope="module")
def committed_md():
    return (ROOT / "generated" / "AUDIT.md").read_text(encoding="utf-8")


def test_audit_md_opens_with_the_errata(committed, committed_md):
    assert len(committed_md.encode()) <= 150_000, "AUDIT.md must stay within 150 KB"
    pages = sorted((ROOT / "generated" / "audit").glob("*.md"))
    assert [p.stem for p in pages] == sorted(families())
    for page in pages:                            # each family's details page, linked from AUDIT.md
        assert f"](audit/{page.name})" in committed_md
        assert len(page.read_bytes()) <= 150_000, page.name
    head = committed_md.split("\n## ")
    assert head[1].startswith("Errata\n")                  # the first section
    errata = head[1].splitlines()
    rows = [r for r in errata if r.startswith("| [")]
    for row in rows:                              # each row links to its section
        fid = row[3:].split("](")[0]
        page, anchor = row.split("](", 1)[1].split(")", 1)[0].split("#")
        assert f'<a id="{anchor}"></a>' in (ROOT / "generated" / page).read_text(encoding="utf-8"), fid
    wrong = [f["id"] for f in committed["findings"] if f["verdict"] != "correct"]
    assert [r[3:].split("](")[0] for r in rows] == wrong
    for f, row in zip((f for f in committed["findings"] if f["verdict"] != "correct"), rows):
        assert f"| {f['verdict']} |" in row, row
    assert "\n## Verdicts\n" in committed_md
    for verdict in audit.VERDICTS:
        assert f"| `{verdict}` |" in committed_md
    # a matrix larger than 3×3 is folded, in the family pages
    assert "<details><summary>" in (ROOT / "generated" / "audit" / "imu.md").read_text(encoding="utf-8")


def _cli_lines(capsys, *args):
    from derive import cli
    assert cli.main(["audit", "--out", str(ROOT / "generated"), *args]) == 0
    return capsys.readouterr().out.splitlines()


def test_audit_wrong_prints_the_errata_only(committed, capsys):
    out = _cli_lines(capsys, "--wrong")
    assert max(len(line) for line in out) <= 160
    wrong = [f["id"] for f in committed["findings"] if f["verdict"] != "correct"]
    rows = out[2:2 + 2 * len(wrong)]
    assert [line.split()[0] for line in rows[::2]] == wrong
    assert all(line.startswith("    fix: ") for line in rows[1::2])
    correct = {f["id"] for f in committed["findings"] if f["verdict"] == "correct"}
    assert not [line for line in out if line.split() and line.split()[0] in correct]


def test_audit_table_keeps_to_160_characters(committed, capsys):
    out = _cli_lines(capsys)
    assert max(len(line) for line in out) <= 160
    assert any("slamjac audit --json" in line for line in out)      # a cut explanation says where
    for f in committed["findings"]:
        assert any(line.startswith(f["id"] + " ") for line in out), f["id"]


def test_audit_wrong_and_json_exclude_each_other(capsys):
    from derive import cli
    assert cli.main(["audit", "--out", str(ROOT / "generated"), "--wrong", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--wrong" in err[0] and "--json" in err[0]
