"""The command line (`python -m derive …`, the `slamjac` console script): DESIGN.md's
"Command line" contract and docs/command-line.md — exit codes, the stale-file report,
determinism, list and audit read from the output folder without deriving (and --fresh
derives), the default output folder, and one clear line (no traceback) for bad input.

Every command runs in a subprocess from the repository root unless a test says
otherwise. Nothing here writes to generated/: every `generate` gets --out into a
temporary folder. (The full runs: one generate here, under PYTHONHASHSEED=0, and
`check`; test_hardening_generator.py adds one with -j 2 under another seed, and
test_packaging.py one from the installed wheel under a third.)
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
# A safety net only (≥ 10× the expected time): a full generate from scratch takes 45–110 s
# alone on this kind of machine, several times that on a loaded one.
TIMEOUT = 3600


def _env(hashseed=None):
    env = dict(os.environ)
    env.pop("PYTHONHASHSEED", None)
    if hashseed is not None:
        env["PYTHONHASHSEED"] = str(hashseed)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run(*args, hashseed=None, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=cwd,
                          env=_env(hashseed), capture_output=True, text=True, timeout=TIMEOUT)


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def _describe(proc):
    return f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"


class _Background:
    """Slow commands (each derives and audits everything, several seconds) started
    together at the first use and collected on demand, so the file's wall time is about
    the longest chain rather than the sum."""

    def __init__(self):
        self.procs, self.results = {}, {}

    def start(self, key, *args, hashseed=None):
        self.procs[key] = subprocess.Popen(
            [sys.executable, "-m", "derive", *map(str, args)], cwd=REPO, env=_env(hashseed),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def result(self, key):
        if key not in self.results:
            proc = self.procs[key]
            stdout, stderr = proc.communicate(timeout=TIMEOUT)
            self.results[key] = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
        return self.results[key]

    def close(self):
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


@pytest.fixture(scope="module")
def background(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    bg = _Background()
    bg.start("proc", "generate", "--out", "/proc/x")
    blocker = root / "a_file"
    blocker.write_text("I am a file\n", encoding="utf-8")
    bg.blocker = blocker
    bg.start("under_file", "generate", "--out", blocker / "sub")
    bg.start("is_file", "generate", "--out", blocker)
    yield bg
    bg.close()


@pytest.fixture(scope="module")
def two_generations(full_generation):
    """The session's one full `generate --out` run, under PYTHONHASHSEED=0 (conftest.py;
    the name is from when there were two: the committed tree, made under a random seed,
    is the other side now). Determinism across hash seeds and -j is proved without the
    cache on a subset (test_hardening_generator.py), and from scratch by CI's check."""
    out, proc = full_generation
    assert proc.returncode == 0, f"generate (PYTHONHASHSEED=0) failed: {_describe(proc)}"
    return {0: out}, {0: (proc.returncode, proc.stdout, proc.stderr)}


# --- generate / check -----------------------------------------------------------------
def test_generate_writes_the_documented_layout(two_generations):
    outs, results = two_generations
    files = set(_tree(outs[0]))
    for required in ("kernels.json", "audit.json", "AUDIT.md", "cpp/include/slamjac/slamjac.h",
                     "python/slamjac_kernels/__init__.py", ".slamjac-output"):
        assert required in files, f"generate did not write {required}"
    # the marker lists every file of the folder but itself
    marker = (outs[0] / ".slamjac-output").read_text(encoding="utf-8").splitlines()
    assert sorted(line for line in marker if not line.startswith("#")) == sorted(files - {".slamjac-output"})
    kernels = json.loads((outs[0] / "kernels.json").read_text(encoding="utf-8"))
    for k in kernels:
        assert f"cpp/include/{k['cpp_header']}" in files
        module_path = "python/" + k["python_module"].replace(".", "/") + ".py"
        assert module_path in files
    # progress goes to stderr, and no leftover staging folders next to the output
    rc, stdout, stderr = results[0]
    assert stderr.strip(), "generate printed no progress on stderr"
    leftovers = [p.name for p in outs[0].parent.iterdir() if p.name.startswith(".")]
    assert not leftovers, leftovers


def test_check_passes_on_the_committed_tree(two_generations):
    proc = run("check")
    assert proc.returncode == 0, _describe(proc)
    assert "Traceback" not in proc.stderr


def test_committed_tree_equals_a_fresh_generation(two_generations):
    # The same fact as `check`, compared here directly so a failure names the files. The
    # committed tree was made under a random hash seed, this run under 0: the output does
    # not depend on it (nor, test_hardening_generator.py, on -j).
    outs, _ = two_generations
    fresh, committed = _tree(outs[0]), _tree(GENERATED)
    assert sorted(set(fresh) - set(committed)) == [], "missing from generated/"
    assert sorted(set(committed) - set(fresh)) == [], "in generated/ but not generated"
    assert [n for n in fresh if fresh[n] != committed[n]] == [], "out of date in generated/"


def test_check_reports_stale_missing_and_extra_files(two_generations, tmp_path):
    # One check run on a copy of a fresh generation with one file edited, one deleted
    # and one added: exactly those three are reported, and the exit status is 1.
    outs, _ = two_generations
    copy = tmp_path / "generated"
    shutil.copytree(outs[0], copy)
    kernels = json.loads((copy / "kernels.json").read_text(encoding="utf-8"))
    edited = Path("cpp/include") / kernels[0]["cpp_header"]
    with open(copy / edited, "a", encoding="utf-8") as fh:
        fh.write("// a hand edit\n")
    missing = Path("python/slamjac_kernels/__init__.py")
    (copy / missing).unlink()
    (copy / "stray.txt").write_text("not generated\n", encoding="utf-8")
    # (the control, a check that passes on an unedited tree: test_check_passes_on_the_committed_tree)
    proc = run("check", "--out", copy)
    assert proc.returncode == 1, _describe(proc)
    assert "Traceback" not in proc.stderr
    listed = sorted(line.strip() for line in proc.stdout.splitlines()[1:] if line.strip())
    assert str(edited) in listed and str(missing) in listed, proc.stdout
    assert any(line.startswith("stray.txt") for line in listed), proc.stdout
    assert len(listed) == 3, proc.stdout          # and nothing else


# --- list and audit ---------------------------------------------------------------------------
def test_list_json(two_generations):
    proc = run("list", "--json")
    assert proc.returncode == 0, _describe(proc)
    assert proc.stdout == (GENERATED / "kernels.json").read_text(encoding="utf-8")   # read, not derived
    listing = json.loads(proc.stdout)
    assert isinstance(listing, list) and listing
    names = [k["name"] for k in listing]
    assert len(names) == len(set(names))
    for k in listing:
        for key in ("name", "family", "cpp_header", "python_module", "python_function",
                    "inputs", "outputs", "op_count", "equations"):
            assert key in k, f"{k.get('name')}: no {key!r}"
        assert isinstance(k["op_count"], int) and k["op_count"] > 0
        # a kernel cites the notes' equations, or no section at all (a family the notes lack)
        assert (k["equations"] or not k["section"]) and all(isinstance(e, str) for e in k["equations"])
        assert k["cpp_header"].endswith(".h") and k["cpp_header"].startswith(f"slamjac/{k['family']}/")
        for inp in k["inputs"]:
            assert {"name", "kind", "shape", "retraction"} <= set(inp), inp
            assert inp["kind"] in ("vector", "rotation", "intrinsics", "scalar", "quaternion", "matrix")
            assert all(isinstance(n, int) and n > 0 for n in inp["shape"])
        input_names = {i["name"] for i in k["inputs"]}
        residuals = [o for o in k["outputs"] if o["main"]]
        assert len(residuals) == 1 and residuals[0] is k["outputs"][0]
        assert all(o["role"] in ("residual", "value", "jacobian") for o in k["outputs"])
        assert all(o["role"] == "value" for o in k["outputs"] if not o["main"] and o["role"] != "jacobian")
        assert all((o["jacobian_of"] is None) == (o["role"] != "jacobian") for o in k["outputs"])
        for out in k["outputs"]:
            assert {"name", "shape", "wrt"} <= set(out), out
            if out["jacobian_of"] is not None:
                assert out["wrt"] and set(out["wrt"]) <= input_names
                assert out["retraction"]
                assert out["shape"][0] == residuals[0]["shape"][0]
    # the committed listing is a fresh generation's kernels.json
    outs, _ = two_generations
    assert listing == json.loads((outs[0] / "kernels.json").read_text(encoding="utf-8"))


def test_list_table():
    proc = run("list")
    assert proc.returncode == 0, _describe(proc)
    listing = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    assert len(lines) == len(listing)
    for k in listing:
        assert any(line.startswith(k["name"]) for line in lines), k["name"]


# Prepended to a child interpreter: SymPy and Jinja2 cannot be imported there, so a
# command that derives or renders anything fails.
_NO_PIPELINE = textwrap.dedent("""
    import importlib.abc, sys
    class _Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in ("sympy", "jinja2"):
                raise ImportError(f"{name} is blocked in this test")
            return None
    sys.meta_path.insert(0, _Blocker())
    from derive.cli import main
    sys.argv[0] = "slamjac"
    sys.exit(main(sys.argv[1:]))
    """)


def run_without_pipeline(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-c", _NO_PIPELINE, *map(str, args)], cwd=cwd,
                          env=_env(), capture_output=True, text=True, timeout=TIMEOUT)


@pytest.mark.parametrize("argv,name", [(["list", "--json"], "kernels.json"),
                                       (["audit", "--json"], "audit.json")])
def test_list_and_audit_read_the_committed_json_without_sympy(argv, name, tmp_path):
    # From the repository and from an unrelated folder (the generator's own copy, here the
    # source tree's generated/): the committed file, byte for byte, with SymPy and Jinja2
    # unimportable: nothing is derived.
    for cwd in (REPO, tmp_path):
        proc = run_without_pipeline(*argv, cwd=cwd)
        assert proc.returncode == 0, _describe(proc)
        assert proc.stdout == (GENERATED / name).read_text(encoding="utf-8"), cwd


def test_audit_table_reads_audit_json():
    proc = run_without_pipeline("audit")
    assert proc.returncode == 0, _describe(proc)
    findings = json.loads((GENERATED / "audit.json").read_text(encoding="utf-8"))["findings"]
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 + len(findings) + 2            # header, rule, one per finding, blank, counts
    for finding, line in zip(findings, lines[2:]):
        assert line.split()[:2] == [finding["id"], finding["equation"]], line
    counts = {v: sum(f["verdict"] == v for f in findings) for v in dict.fromkeys(f["verdict"] for f in findings)}
    assert all(f"{n} {v}" in lines[-1] for v, n in counts.items()), lines[-1]


def _hand_made_output(folder: Path) -> tuple[list, dict]:
    """An output folder holding a one-kernel kernels.json and a one-finding audit.json,
    written here by hand (not slamjac's): what list and audit --out print."""
    folder.mkdir()
    listing = [{"name": "HandMadeKernel", "family": "handmade", "op_count": 7,
                "outputs": [{"name": "e", "shape": [3]}, {"name": "J_x", "shape": [3, 2]}]}]
    report = {"source": "a test", "findings": [
        {"id": "handmade.eq1", "equation": "1", "quantity": "q", "verdict": "typo",
         "explanation": "First sentence. Second sentence."}]}
    (folder / "kernels.json").write_text(json.dumps(listing), encoding="utf-8")
    (folder / "audit.json").write_text(json.dumps(report), encoding="utf-8")
    return listing, report


def test_list_and_audit_read_the_folder_given(tmp_path):
    folder = tmp_path / "out"
    _hand_made_output(folder)
    table = run_without_pipeline("list", "--out", folder, cwd=tmp_path)
    assert table.returncode == 0, _describe(table)
    assert table.stdout.split() == ["HandMadeKernel", "handmade", "ops", "7", "e", "3,", "J_x", "3×2"]
    as_json = run_without_pipeline("list", "--json", "--out", folder)
    assert as_json.stdout == (folder / "kernels.json").read_text(encoding="utf-8")
    audit = run_without_pipeline("audit", "--out", folder)
    assert audit.returncode == 0, _describe(audit)
    row = audit.stdout.splitlines()[2]
    assert row.split() == ["handmade.eq1", "1", "q", "typo", "First", "sentence."], row
    assert audit.stdout.splitlines()[-1] == "1 typo"


def test_list_and_audit_fresh_derive(tmp_path, monkeypatch, capsys):
    # --fresh goes through the pipeline (here a stand-in for build_outputs that returns
    # one made-up family), not through the folder's files.
    from derive import cli
    from derive import pipeline
    listing, report = _hand_made_output(tmp_path / "out")
    calls = []

    def fake_build_outputs(names, with_audit, jobs=None, progress=None, use_cache=True):
        calls.append((list(names), with_audit, jobs))
        outputs = {name: pipeline.FamilyOutput(name, listing=listing if k == 0 else []) for k, name in enumerate(names)}
        audit = {Path("audit.json"): json.dumps(report) + "\n"} if with_audit else {}
        return outputs, audit

    monkeypatch.setattr(pipeline, "build_outputs", fake_build_outputs)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["list", "--fresh", "--json", "-j", "3", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out) == listing
    assert calls == [(list(pipeline.families()), False, 3)]
    assert cli.main(["audit", "--fresh", "--quiet"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "1 typo"
    assert calls[1] == ([], True, None)        # the audit's jobs alone


def test_bare_slamjac_lists_the_subcommands():
    proc = run()
    assert proc.returncode == 0, _describe(proc)
    assert proc.stderr == ""
    listed = [m.group(1) for m in re.finditer(r"^    (\S+)  +\S", proc.stdout, re.MULTILINE)]
    assert listed == ["generate", "check", "list", "audit", "verify"], proc.stdout
    assert ".slamjac-output" in proc.stdout            # how an output folder is recognised


def test_the_help_and_the_marker_agree_with_the_pipeline():
    from derive import cli, output, pipeline
    assert cli.MARKER_NAME == str(output.MARKER)
    assert cli.MAX_DEFAULT_JOBS == pipeline.MAX_DEFAULT_JOBS


def test_the_default_output_is_the_repositorys_generated(tmp_path, monkeypatch):
    from derive import cli
    monkeypatch.chdir(REPO / "docs")
    assert cli.default_output() == GENERATED
    # a project of another name, or a slamjac pyproject without derive/, is not the repository
    for name, with_derive in (("other", True), ("slamjac", False)):
        project = tmp_path / f"{name}-{with_derive}"
        (project / "sub").mkdir(parents=True)
        (project / "pyproject.toml").write_text(f'[project]\nname = "{name}"\n', encoding="utf-8")
        if with_derive:
            (project / "derive").mkdir()
        monkeypatch.chdir(project / "sub")
        assert cli.find_repository() is None
        with pytest.raises(cli.UsageError, match="--out"):
            cli.default_output()
    (tmp_path / "slamjac-False" / "derive").mkdir()          # now it is one (the control)
    assert cli.find_repository() == (tmp_path / "slamjac-False").resolve()
    assert cli.default_output() == (tmp_path / "slamjac-False" / "generated").resolve()


@pytest.mark.parametrize("command", ["generate", "check"])
def test_out_is_required_outside_the_repository(tmp_path, command):
    proc = run(command, "--quiet" if command == "generate" else "-j1", cwd=tmp_path)
    _assert_one_clear_error(proc, "--out")
    assert list(tmp_path.iterdir()) == []


def test_a_misspelt_name_gets_a_suggestion(tmp_path):
    proc = run("generate", "--only", "quaternon", "--out", tmp_path / "out")
    _assert_one_clear_error(proc, "quaternon", "did you mean 'quaternion'?")
    assert not (tmp_path / "out").exists()


def test_a_foreign_folder_is_refused_and_left_alone(tmp_path):
    # not empty and no marker: one line, before any derivation (no progress), nothing touched
    folder = tmp_path / "project"
    (folder / "src").mkdir(parents=True)
    (folder / "src" / "main.cpp").write_text("int main() {}\n", encoding="utf-8")
    (folder / "kernels.json").write_text("[]\n", encoding="utf-8")    # a look-alike is not enough
    before = _tree(folder)
    proc = run("generate", "--only", "quaternion", "--out", folder)
    _assert_one_clear_error(proc, str(folder), ".slamjac-output")
    assert "derived" not in proc.stderr
    assert _tree(folder) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["project"]      # no staging folder left


# --- bad input: one clear line on stderr, exit 2, no traceback -------------------------------
def _assert_one_clear_error(proc, *needles):
    assert proc.returncode == 2, _describe(proc)
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, proc.stderr
    assert errors[0].startswith("slamjac: error: "), errors[0]
    assert proc.stderr.rstrip().splitlines()[-1] == errors[0]   # the last thing said
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])


def test_unknown_kernel_name(tmp_path):
    out = tmp_path / "out"
    proc = run("generate", "--only", "nope", "--out", out)
    _assert_one_clear_error(proc, "nope")
    assert not out.exists()


def test_unwritable_output_folder_under_proc(background):
    _assert_one_clear_error(background.result("proc"), "/proc/x")


def test_output_folder_under_a_file(background):
    _assert_one_clear_error(background.result("under_file"), "sub")
    assert background.blocker.read_text(encoding="utf-8") == "I am a file\n"


def test_output_folder_is_a_file(background):
    _assert_one_clear_error(background.result("is_file"), "a_file")
    assert background.blocker.read_text(encoding="utf-8") == "I am a file\n"


@pytest.mark.parametrize("argv", [["frobnicate"], ["list", "--bogus"],
                                  ["generate", "--only"], ["audit", "extra"]],
                         ids=["unknown-subcommand", "unknown-option",
                              "missing-value", "extra-argument"])
def test_bad_arguments(argv):
    proc = run(*argv)
    _assert_one_clear_error(proc)
    assert proc.stdout == ""
