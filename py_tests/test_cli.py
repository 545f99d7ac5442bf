"""The command line (`python -m derive …`, the `slamjac` console script): DESIGN.md's
"Command line" contract — exit codes, the stale-file report, determinism, list --json,
and one clear line (no traceback) for bad input.

Every command runs in a subprocess from the repository root. Nothing here writes to
generated/: every `generate` gets --out into a temporary folder.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
TIMEOUT = 600      # a full generate takes ~45 s alone, several times that on a loaded machine


def _env(hashseed=None):
    env = dict(os.environ)
    env.pop("PYTHONHASHSEED", None)
    if hashseed is not None:
        env["PYTHONHASHSEED"] = str(hashseed)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run(*args, hashseed=None):
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=REPO,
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
    bg.outs = {seed: root / f"seed{seed}" for seed in (0, 12345)}
    for seed, out in bg.outs.items():
        bg.start(("generate", seed), "generate", "--out", out, hashseed=seed)
    bg.start("check", "check")
    bg.start("proc", "generate", "--out", "/proc/x")
    blocker = root / "a_file"
    blocker.write_text("I am a file\n", encoding="utf-8")
    bg.blocker = blocker
    bg.start("under_file", "generate", "--out", blocker / "sub")
    bg.start("is_file", "generate", "--out", blocker)
    yield bg
    bg.close()


@pytest.fixture(scope="module")
def two_generations(background):
    """Two full `generate --out` runs under different hash seeds."""
    results = {}
    for seed in background.outs:
        proc = background.result(("generate", seed))
        assert proc.returncode == 0, f"generate (PYTHONHASHSEED={seed}) failed: {_describe(proc)}"
        results[seed] = (proc.returncode, proc.stdout, proc.stderr)
    return background.outs, results


# --- generate / check -----------------------------------------------------------------
def test_generate_is_deterministic_across_hash_seeds(two_generations):
    outs, _ = two_generations
    a, b = (_tree(out) for out in outs.values())
    assert a, "generate wrote nothing"
    assert sorted(a) == sorted(b)
    differing = [name for name in a if a[name] != b[name]]
    assert not differing, f"files differ between PYTHONHASHSEED=0 and 12345: {differing}"


def test_generate_writes_the_documented_layout(two_generations):
    outs, results = two_generations
    files = set(_tree(outs[0]))
    for required in ("kernels.json", "audit.json", "AUDIT.md", "cpp/include/slamjac/slamjac.h",
                     "python/slamjac_kernels/__init__.py"):
        assert required in files, f"generate did not write {required}"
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


def test_check_passes_on_the_committed_tree(background):
    proc = background.result("check")
    assert proc.returncode == 0, _describe(proc)
    assert "Traceback" not in proc.stderr


def test_committed_tree_equals_a_fresh_generation(two_generations):
    # The same fact as `check`, compared here directly so a failure names the files.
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
    # (the untouched other generation is checked at the same time: it must pass)
    bg = _Background()
    bg.start("copy", "check", "--out", copy)
    bg.start("clean", "check", "--out", outs[12345])
    try:
        proc, clean = bg.result("copy"), bg.result("clean")
    finally:
        bg.close()
    assert clean.returncode == 0, _describe(clean)
    assert proc.returncode == 1, _describe(proc)
    assert "Traceback" not in proc.stderr
    listed = sorted(line.strip() for line in proc.stdout.splitlines()[1:] if line.strip())
    assert str(edited) in listed and str(missing) in listed, proc.stdout
    assert any(line.startswith("stray.txt") for line in listed), proc.stdout
    assert len(listed) == 3, proc.stdout          # and nothing else


# --- list --------------------------------------------------------------------------------
def test_list_json(two_generations):
    proc = run("list", "--json")
    assert proc.returncode == 0, _describe(proc)
    listing = json.loads(proc.stdout)
    assert isinstance(listing, list) and listing
    names = [k["name"] for k in listing]
    assert len(names) == len(set(names))
    for k in listing:
        for key in ("name", "family", "cpp_header", "python_module", "python_function",
                    "inputs", "outputs", "op_count", "equations"):
            assert key in k, f"{k.get('name')}: no {key!r}"
        assert isinstance(k["op_count"], int) and k["op_count"] > 0
        assert k["equations"] and all(isinstance(e, str) for e in k["equations"])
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
    # the listing is the generated kernels.json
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


@pytest.mark.parametrize("argv", [["frobnicate"], [], ["list", "--bogus"],
                                  ["generate", "--only"], ["audit", "extra"]],
                         ids=["unknown-subcommand", "no-subcommand", "unknown-option",
                              "missing-value", "extra-argument"])
def test_bad_arguments(argv):
    proc = run(*argv)
    _assert_one_clear_error(proc)
    assert proc.stdout == ""
