"""The generator under stress: byte-reproducibility with -j parallelism and other hash
seeds, one clear line for a broken template, progress on stderr (plain lines, a bar on a
terminal, nothing with --quiet), and interruptions (Ctrl-C, a crash mid-write) that leave
the output folder exactly as it was.

Every run writes into a temporary copy of generated/ or a temporary --out; nothing here
touches generated/ itself. (test_cli.py already compares two full runs under two hash
seeds and runs `check`; the full run here adds -j 2 under a third seed.)
"""

from __future__ import annotations

import json
import os
import pty
import re
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from derive import notes
from derive.codegen import driver

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
TIMEOUT = 900          # a full run on a loaded 2-core machine
KERNELS = json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
FAMILIES = list(dict.fromkeys(k["family"] for k in KERNELS))
SMALLEST = min(FAMILIES, key=lambda f: sum(k["family"] == f for k in KERNELS))
LARGEST = max(FAMILIES, key=lambda f: sum(k["family"] == f for k in KERNELS))


def _env(hashseed=None, **extra):
    env = dict(os.environ)
    env.pop("PYTHONHASHSEED", None)
    if hashseed is not None:
        env["PYTHONHASHSEED"] = str(hashseed)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.update(extra)
    return env


def run(*args, hashseed=None, **extra):
    return subprocess.run([sys.executable, "-m", "derive", *map(str, args)], cwd=REPO,
                          env=_env(hashseed, **extra), capture_output=True, text=True, timeout=TIMEOUT)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def describe(proc):
    return f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"


def differing(a: dict, b: dict) -> list[str]:
    return sorted(set(a) ^ set(b)) + sorted(n for n in set(a) & set(b) if a[n] != b[n])


@pytest.fixture
def copy_of_generated(tmp_path):
    out = tmp_path / "generated"
    shutil.copytree(GENERATED, out, ignore=shutil.ignore_patterns("__pycache__"))
    return out


def leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}"))


def one_error_line(proc, *needles):
    assert proc.returncode == 2, describe(proc)
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0].startswith("slamjac: error: "), proc.stderr
    for needle in needles:
        assert needle in errors[0], (needle, errors[0])


# --- reproducibility ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def parallel_run(tmp_path_factory):
    """One full `generate -j 2` under PYTHONHASHSEED=777 (the committed tree was made with
    -j 1; `check` in CI redoes -j 1 under a random seed)."""
    out = tmp_path_factory.mktemp("parallel") / "gen"
    return out, run("generate", "-j", "2", "--out", out, hashseed=777)


def test_parallel_full_run_is_byte_identical_to_the_committed_tree(parallel_run):
    out, proc = parallel_run
    assert proc.returncode == 0, describe(proc)
    fresh, committed = tree(out), tree(GENERATED)
    assert fresh, "generate -j 2 wrote nothing"
    assert differing(fresh, committed) == []
    assert leftovers(out) == []


def test_progress_lines_name_every_family_and_its_audit(parallel_run):
    # stderr is a pipe here: one plain line per family's derivation and one per family's
    # audit (each a job of its own), each timed
    _, proc = parallel_run
    assert proc.returncode == 0, describe(proc)
    steps = [line for line in proc.stderr.splitlines() if line.startswith("slamjac: [")]
    audited = list(notes.families())
    total = len(FAMILIES) + sum(driver.AUDIT_PARTS.values())   # a job per family and per audit slice
    assert len(steps) == total, proc.stderr
    assert sorted(int(line.split("[")[1].split("/")[0]) for line in steps) == list(range(1, total + 1))
    for fam in FAMILIES:
        n = sum(k["family"] == fam for k in KERNELS)
        assert any(f"] {fam}: {n} kernels derived in " in line and line.endswith(" s") for line in steps), fam
    for fam in audited:
        # all its formulas, in one job or in parts ("audit of imu (part 1/2): 34 formulas in …")
        counts = [int(m.group(1)) for line in steps
                  for m in re.finditer(rf"audit of {fam}(?: \(part \d+/\d+\))?: (\d+) formulas in \d+\.\d s", line)]
        assert counts and sum(counts) == len(notes.families()[fam].FORMULAS), (fam, proc.stderr)
    assert "\r" not in proc.stderr and "\x1b" not in proc.stderr     # no bar in a log
    assert proc.stderr.rstrip().splitlines()[-1].startswith("slamjac: wrote ")
    assert proc.stdout == ""


@pytest.mark.parametrize("hashseed,jobs", [(1, 1), (31337, 2)])
def test_partial_run_reproduces_the_committed_files(copy_of_generated, hashseed, jobs):
    # Regenerating two families in place (-j 1 and -j 2, two hash seeds) changes no byte.
    two = [FAMILIES[0], SMALLEST] if SMALLEST != FAMILIES[0] else FAMILIES[:2]
    proc = run("generate", "--only", *two, "-j", jobs, "--out", copy_of_generated, hashseed=hashseed)
    assert proc.returncode == 0, describe(proc)
    assert differing(tree(copy_of_generated), tree(GENERATED)) == []
    assert leftovers(copy_of_generated) == []


# --- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("jobs", [1, 2])
def test_template_error_is_one_line_and_leaves_the_output_alone(copy_of_generated, tmp_path, jobs):
    templates = tmp_path / "templates"
    shutil.copytree(REPO / "templates", templates)
    kernel = templates / "cpp" / "kernel.h.j2"
    lines = kernel.read_text(encoding="utf-8").splitlines(keepends=True)
    lines.insert(3, "{% for x in %}\n")                  # a syntax error on line 4
    kernel.write_text("".join(lines), encoding="utf-8")
    before = tree(copy_of_generated)
    proc = run("generate", "--only", SMALLEST, "-j", jobs, "--out", copy_of_generated,
               SLAMJAC_TEMPLATES=str(templates))
    one_error_line(proc, "kernel.h.j2", ":4")
    assert tree(copy_of_generated) == before
    assert leftovers(copy_of_generated) == []


def test_undefined_template_variable_is_one_line(copy_of_generated, tmp_path):
    templates = tmp_path / "templates"
    shutil.copytree(REPO / "templates", templates)
    family = templates / "python" / "family.py.j2"
    text = family.read_text(encoding="utf-8")
    family.write_text(text + "{{ no_such_field }}\n", encoding="utf-8")
    before = tree(copy_of_generated)
    proc = run("generate", "--only", SMALLEST, "--out", copy_of_generated, SLAMJAC_TEMPLATES=str(templates))
    one_error_line(proc, "python/family.py.j2:", "no_such_field")
    assert tree(copy_of_generated) == before


def test_missing_template_is_one_line(copy_of_generated, tmp_path):
    templates = tmp_path / "templates"
    shutil.copytree(REPO / "templates", templates)
    (templates / "cpp" / "kernel.h.j2").unlink()
    proc = run("generate", "--only", SMALLEST, "--out", copy_of_generated, SLAMJAC_TEMPLATES=str(templates))
    one_error_line(proc, "kernel.h.j2")


def test_unknown_name_among_known_ones(copy_of_generated):
    before = tree(copy_of_generated)
    proc = run("generate", "--only", FAMILIES[0], "no_such_family", "--out", copy_of_generated)
    one_error_line(proc, "no_such_family")
    assert tree(copy_of_generated) == before


@pytest.mark.parametrize("jobs", ["0", "-3", "two"])
def test_bad_job_count(jobs):
    proc = run("generate", "-j", jobs, "--out", "/nonexistent/never")
    one_error_line(proc, "job count")


def test_partial_run_into_an_unwritable_folder():
    proc = run("generate", "--only", SMALLEST, "--out", "/proc/slamjac")
    one_error_line(proc, "/proc/slamjac")


# --- progress --------------------------------------------------------------------------------
def test_quiet_silences_progress(tmp_path):
    proc = run("generate", "--only", SMALLEST, "--quiet", "--out", tmp_path / "out")
    assert proc.returncode == 0, describe(proc)
    assert proc.stderr == "" and proc.stdout == ""


def test_progress_is_a_bar_on_a_terminal(tmp_path):
    # stderr on a pseudo-terminal: the bar is redrawn in place (\r, erase to end of line)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "derive", "generate", "--only", SMALLEST,
                             "--out", str(tmp_path / "out")], cwd=REPO, env=_env(),
                            stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    chunks, deadline = [], time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                data = os.read(master, 4096)
            except OSError:                  # the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    proc.wait(timeout=60)
    os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert proc.returncode == 0, text
    assert f"\r[{'#' * 24}] 1/1 {SMALLEST}: " in text, repr(text)
    assert "\x1b[K" in text
    assert "slamjac: wrote " in text


# --- interruptions -----------------------------------------------------------------------------
def _half_then(exc):
    """A write_tree that writes half of the files, then raises `exc` (a crash mid-write)."""
    real = driver.write_tree

    def write_tree(files, root):
        items = sorted(files.items())
        real(dict(items[: len(items) // 2]), root)
        raise exc

    return write_tree


def _fake_outputs(names, with_audit, jobs=1, progress=None):
    """build_outputs without the derivation: every family's committed files, altered."""
    outputs = {}
    for name in names:
        files = {}
        for k in KERNELS:
            if k["family"] == name:
                rel = driver.CPP_ROOT / k["cpp_header"]
                files[rel] = (GENERATED / rel).read_text(encoding="utf-8") + "// new\n"
        rel = driver.PY_ROOT / f"{name}.py"
        files[rel] = (GENERATED / rel).read_text(encoding="utf-8") + "# new\n"
        headers = [k["cpp_header"] for k in KERNELS if k["family"] == name]
        # a family's helpers next to its kernels (EXTRA_TEMPLATES), unchanged
        for _, target in getattr(driver.families()[name], "EXTRA_TEMPLATES", ()):
            rel = (driver.CPP_ROOT if target.endswith(".h") else driver.PY_ROOT) / target
            files[rel] = (GENERATED / rel).read_text(encoding="utf-8")
            headers += [target] if target.endswith(".h") else []
        outputs[name] = driver.FamilyOutput(name, files, headers,
                                            [k for k in KERNELS if k["family"] == name], 1, 0.0)
    audit = {driver.Path("audit.json"): "{}\n", driver.Path("AUDIT.md"): "new\n"} if with_audit else {}
    return outputs, audit


@pytest.mark.parametrize("only", [None, "partial"], ids=["full", "only"])
@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError], ids=["ctrl-c", "crash"])
def test_interrupted_mid_write_leaves_the_folder_as_it_was(copy_of_generated, monkeypatch, only, exc):
    monkeypatch.setattr(driver, "build_outputs", _fake_outputs)
    monkeypatch.setattr(driver, "write_tree", _half_then(exc("mid-write")))
    before = tree(copy_of_generated)
    with pytest.raises(exc):
        driver.generate(copy_of_generated, [SMALLEST] if only else None)
    assert tree(copy_of_generated) == before
    assert leftovers(copy_of_generated) == []


@pytest.mark.parametrize("only", [None, "partial"], ids=["full", "only"])
def test_the_same_run_uninterrupted_does_replace_the_files(copy_of_generated, monkeypatch, only):
    # The control for the test above: the altered files do reach the folder when nothing
    # fails (the index files, rendered from the unchanged listing, stay the same).
    monkeypatch.setattr(driver, "build_outputs", _fake_outputs)
    driver.generate(copy_of_generated, [SMALLEST] if only else None)
    families = [SMALLEST] if only else FAMILIES
    expected = {str(driver.CPP_ROOT / k["cpp_header"]) for k in KERNELS if k["family"] in families}
    expected |= {str(driver.PY_ROOT / f"{f}.py") for f in families}
    if not only:
        expected |= {"audit.json", "AUDIT.md"}
    assert set(differing(tree(copy_of_generated), tree(GENERATED))) == expected
    assert leftovers(copy_of_generated) == []


@pytest.mark.parametrize("jobs", [1, 2])
def test_ctrl_c_during_a_real_run(copy_of_generated, jobs):
    # A real process, Ctrl-C delivered to its whole process group (as a terminal does)
    # while it derives (the largest family: seconds of work, so it is still running):
    # exit 130, one line, the folder untouched, no staging folder left.
    before = tree(copy_of_generated)
    proc = subprocess.Popen([sys.executable, "-m", "derive", "generate", "--only", LARGEST,
                             "-j", str(jobs), "--out", str(copy_of_generated)], cwd=REPO, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while not leftovers(copy_of_generated) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)                     # the staging folder exists: the run has started
    assert proc.poll() is None, "generate finished before it could be interrupted"
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, stderr)
    assert "Traceback" not in stderr, stderr
    assert stderr.rstrip().splitlines()[-1] == "slamjac: interrupted; the output folder was left as it was"
    assert tree(copy_of_generated) == before
    assert leftovers(copy_of_generated) == []
