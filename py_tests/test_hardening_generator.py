"""The generator under stress: byte-reproducibility with -j parallelism and other hash
seeds, one clear line for a broken template, progress on stderr (plain lines, a bar on a
terminal, nothing with --quiet), interruptions (Ctrl-C, a crash mid-write) that leave
the output folder exactly as it was, and the user's files in an output folder (files
its .slamjac-output does not list), which survive every path: a full run, --only, -j,
Ctrl-C and a crash.

Every run writes into a temporary copy of generated/ or a temporary --out; nothing here
touches generated/ itself. (test_cli.py compares a full run under PYTHONHASHSEED=0 with
the committed tree and runs `check`; the full run here adds -j 2 under another seed.)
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
from derive import output, pipeline

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"
TIMEOUT = 3600         # a safety net (≥ 10× a full run from scratch on a slow machine)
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


# Files a user put into an output folder, at its top and next to generated files.
USER_FILES = {"NOTES.txt": b"my notes\n", "cpp/include/slamjac/mine/extra.h": b"// mine\n",
              "python/slamjac_kernels/my_helper.py": b"x = 1\n"}


def add_user_files(out: Path) -> dict[str, bytes]:
    for rel, data in USER_FILES.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(data)
    return dict(USER_FILES)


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
STALE = "cpp/include/slamjac/quaternion/a_kernel_since_removed.h"


@pytest.fixture(scope="module")
def parallel_run(tmp_path_factory, full_generation):      # (after the session's full run)
    """One full `generate -j 2` under PYTHONHASHSEED=777 (the committed tree was made with
    -j 1; `check` in CI redoes -j 1 under a random seed), into a copy of generated/ that
    a user has added files to, with one generated file edited and one file slamjac wrote
    once (its marker lists it) that no kernel produces any more."""
    out = tmp_path_factory.mktemp("parallel") / "gen"
    shutil.copytree(GENERATED, out, ignore=shutil.ignore_patterns("__pycache__"))
    user = add_user_files(out)
    (out / STALE).write_text("// an old kernel\n", encoding="utf-8")
    with open(out / ".slamjac-output", "a", encoding="utf-8") as fh:
        fh.write(STALE + "\n")
    edited = out / "python" / "slamjac_kernels" / f"{SMALLEST}.py"
    edited.write_text(edited.read_text(encoding="utf-8") + "# a hand edit\n", encoding="utf-8")
    return out, user, run("generate", "-j", "2", "--out", out, hashseed=777)


def test_parallel_full_run_is_byte_identical_to_the_committed_tree(parallel_run):
    # what slamjac wrote is the committed tree again (the edit undone, the stale file
    # removed), and the user's files are still there
    out, user, proc = parallel_run
    assert proc.returncode == 0, describe(proc)
    fresh, committed = tree(out), tree(GENERATED)
    assert {name: fresh.pop(name, None) for name in user} == user
    assert fresh, "generate -j 2 wrote nothing"
    assert differing(fresh, committed) == []
    assert leftovers(out) == []


def test_progress_lines_name_every_family_and_its_audit(parallel_run):
    # stderr is a pipe here: one plain line per family's derivation and one per family's
    # audit (each a job of its own), each timed
    _, _, proc = parallel_run
    assert proc.returncode == 0, describe(proc)
    steps = [line for line in proc.stderr.splitlines() if line.startswith("slamjac: [")]
    audited = list(notes.families())
    own = [pipeline.audit_parts(f) for f in audited if pipeline.audit_in_own_jobs(f)]
    total = len(FAMILIES) + sum(own)   # a job per family and per audit slice of its own
    assert len(steps) == total, proc.stderr
    assert sorted(int(line.split("[")[1].split("/")[0]) for line in steps) == list(range(1, total + 1))
    # (a job the session's derivation cache holds says "from the cache" instead of its time)
    for fam in FAMILIES:
        n = sum(k["family"] == fam for k in KERNELS)
        assert any(re.search(rf"\] {fam}: {n} kernels (derived in \d+\.\d s|from the cache)($|;)", line)
                   for line in steps), fam
    for fam in audited:
        # all its formulas, in one job or in parts ("audit of imu (part 1/2): 34 formulas in …")
        counts = [int(m.group(1)) for line in steps
                  for m in re.finditer(rf"audit of {fam}(?: \(part \d+/\d+\))?: (\d+) formulas "
                                       rf"(?:in \d+\.\d s|from the cache)", line)]
        assert counts and sum(counts) == len(notes.families()[fam].FORMULAS), (fam, proc.stderr)
    assert "\r" not in proc.stderr and "\x1b" not in proc.stderr     # no bar in a log
    assert proc.stderr.rstrip().splitlines()[-1].startswith("slamjac: wrote ")
    assert proc.stdout == ""


def _without_family(out: Path, family: str) -> None:
    """`out` as if `family` had just been added to derive/ and not generated yet: its files
    gone, and no trace of it in the index files or the marker."""
    gone = {str(pipeline.CPP_ROOT / k["cpp_header"]) for k in KERNELS if k["family"] == family}
    gone.add(str(pipeline.PY_ROOT / f"{family}.py"))
    for rel in gone:
        (out / rel).unlink()
    listing = [k for k in KERNELS if k["family"] != family]
    (out / "kernels.json").write_text(json.dumps(listing, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    for rel, dropped in ((pipeline.CPP_ROOT / "slamjac/slamjac.h", f"/{family}/"),
                         (pipeline.PY_ROOT / "__init__.py", f" {family}\n"),
                         (Path(".slamjac-output"), f"/{family}/")):
        lines = (out / rel).read_text(encoding="utf-8").splitlines(keepends=True)
        kept = [line for line in lines if dropped not in line and line.strip() not in gone]
        if rel.name == "__init__.py":
            kept = [line.replace(f'"{family}", ', "").replace(f', "{family}"', "") for line in kept]
        assert kept != lines, rel
        (out / rel).write_text("".join(kept), encoding="utf-8")


# Determinism, derived from scratch (--no-cache) on a representative subset: reprojection
# (its derivation strategies include reverse mode), relative_pose (Lie-group rule, series
# functions, branches) and the smallest family, removed first so the run must add it back.
DETERMINISM_SUBSET = list(dict.fromkeys([FAMILIES[0], "relative_pose", SMALLEST]))


# One run, at -j 1 under hash seed 1: the committed tree (made at -j 2 under a random seed)
# is the other side, and the session's full run (conftest.py: -j 2 by default here, seed
# 0, from scratch) is compared with it too (test_cli.py).
@pytest.mark.parametrize("hashseed,jobs", [(1, 1)])
def test_partial_run_reproduces_the_committed_files(copy_of_generated, hashseed, jobs):
    # Regenerating three families in place from scratch (-j 1, hash seed 1), one of
    # which the folder does not have yet: the folder is the committed tree again
    # (kernels.json, the umbrella header, __init__ and the marker list the new family at
    # its place), and the user's files are untouched.
    _without_family(copy_of_generated, SMALLEST)
    assert differing(tree(copy_of_generated), tree(GENERATED)) != []
    user = add_user_files(copy_of_generated)
    proc = run("generate", "--only", *DETERMINISM_SUBSET, "-j", jobs, "--no-cache",
               "--out", copy_of_generated, hashseed=hashseed)
    assert proc.returncode == 0, describe(proc)
    assert "audit (audit.json, AUDIT.md) is rewritten by a full run only" in proc.stderr
    after = tree(copy_of_generated)
    assert {name: after.pop(name, None) for name in user} == user
    assert differing(after, tree(GENERATED)) == []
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
    before = tree(copy_of_generated)
    proc = run("generate", "--only", SMALLEST, "--out", copy_of_generated, SLAMJAC_TEMPLATES=str(templates))
    one_error_line(proc, "kernel.h.j2", "SLAMJAC_TEMPLATES")
    assert "derived" not in proc.stderr            # found missing before any derivation
    assert tree(copy_of_generated) == before


@pytest.mark.parametrize("command", ["generate", "check"])
def test_templates_are_looked_for_before_deriving(tmp_path, monkeypatch, command):
    # an empty template folder: the error names the first missing template, and nothing
    # was derived (build_outputs would fail the test)
    def no_derivation(*args, **kwargs):
        raise AssertionError("derived before looking for the templates")

    monkeypatch.setattr(pipeline, "build_outputs", no_derivation)
    monkeypatch.setenv("SLAMJAC_TEMPLATES", str(tmp_path))
    out = tmp_path / "out"
    with pytest.raises(output.PipelineError, match=r"templates not found: .* has no cpp/kernel\.h\.j2"):
        pipeline.generate(out, [SMALLEST]) if command == "generate" else pipeline.check(GENERATED)
    assert not out.exists()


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
    real = output.write_tree

    def write_tree(files, root):
        items = sorted(files.items())
        real(dict(items[: len(items) // 2]), root)
        raise exc

    return write_tree


def _fake_outputs(names, with_audit, jobs=1, progress=None, use_cache=True):
    """build_outputs without the derivation: every family's committed files, altered."""
    outputs = {}
    for name in names:
        files = {}
        for k in KERNELS:
            if k["family"] == name:
                rel = pipeline.CPP_ROOT / k["cpp_header"]
                files[rel] = (GENERATED / rel).read_text(encoding="utf-8") + "// new\n"
        rel = pipeline.PY_ROOT / f"{name}.py"
        files[rel] = (GENERATED / rel).read_text(encoding="utf-8") + "# new\n"
        headers = [k["cpp_header"] for k in KERNELS if k["family"] == name]
        # a kernel's fused linearizations (one header for all its weight forms) and a
        # family's helpers next to its kernels (EXTRA_TEMPLATES), unchanged
        for k in KERNELS:
            for lin_header in sorted({lin["cpp_header"] for lin in k.get("linearizations", ())}
                                     if k["family"] == name else ()):
                rel = pipeline.CPP_ROOT / lin_header
                files[rel] = (GENERATED / rel).read_text(encoding="utf-8")
                headers.append(lin_header)
        for _, target in getattr(pipeline.families()[name], "EXTRA_TEMPLATES", ()):
            rel = (pipeline.CPP_ROOT if target.endswith(".h") else pipeline.PY_ROOT) / target
            files[rel] = (GENERATED / rel).read_text(encoding="utf-8")
            headers += [target] if target.endswith(".h") else []
        outputs[name] = pipeline.FamilyOutput(name, files, headers,
                                            [k for k in KERNELS if k["family"] == name], 1, 0.0)
    audit = {Path("audit.json"): "{}\n", Path("AUDIT.md"): "new\n",
             **{p.relative_to(GENERATED): "new\n" for p in (GENERATED / "audit").glob("*.md")}
             } if with_audit else {}
    return outputs, audit


@pytest.mark.parametrize("only", [None, "partial"], ids=["full", "only"])
@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError], ids=["ctrl-c", "crash"])
def test_interrupted_mid_write_leaves_the_folder_as_it_was(copy_of_generated, monkeypatch, only, exc):
    monkeypatch.setattr(pipeline, "build_outputs", _fake_outputs)
    monkeypatch.setattr(output, "write_tree", _half_then(exc("mid-write")))
    add_user_files(copy_of_generated)
    before = tree(copy_of_generated)
    with pytest.raises(exc):
        pipeline.generate(copy_of_generated, [SMALLEST] if only else None)
    assert tree(copy_of_generated) == before
    assert leftovers(copy_of_generated) == []


@pytest.mark.parametrize("only", [None, "partial"], ids=["full", "only"])
def test_the_same_run_uninterrupted_does_replace_the_files(copy_of_generated, monkeypatch, only):
    # The control for the test above: the altered files do reach the folder when nothing
    # fails (the index files, rendered from the unchanged listing, stay the same).
    monkeypatch.setattr(pipeline, "build_outputs", _fake_outputs)
    user = add_user_files(copy_of_generated)
    (copy_of_generated / "empty folder").mkdir()
    os.symlink("NOTES.txt", copy_of_generated / "a link")
    pipeline.generate(copy_of_generated, [SMALLEST] if only else None)
    # the user's files, folder and link are kept
    assert (copy_of_generated / "empty folder").is_dir()
    assert os.readlink(copy_of_generated / "a link") == "NOTES.txt"
    (copy_of_generated / "empty folder").rmdir()
    (copy_of_generated / "a link").unlink()
    after = tree(copy_of_generated)
    assert {name: after.pop(name, None) for name in user} == user
    for name in user:
        (copy_of_generated / name).unlink()
    families = [SMALLEST] if only else FAMILIES
    expected = {str(pipeline.CPP_ROOT / k["cpp_header"]) for k in KERNELS if k["family"] in families}
    expected |= {str(pipeline.PY_ROOT / f"{f}.py") for f in families}
    if not only:
        expected |= {"audit.json", "AUDIT.md"} | {str(p.relative_to(GENERATED))
                                                  for p in (GENERATED / "audit").glob("*.md")}
    assert set(differing(tree(copy_of_generated), tree(GENERATED))) == expected
    assert leftovers(copy_of_generated) == []


def _default_sigint():
    # A process started in the background of a non-interactive shell (`cmd &`, as a CI
    # runner or nohup may start the suite) inherits SIGINT ignored, and a program that
    # inherits it ignored rightly keeps ignoring it: give the run under test the
    # terminal's default, as a user's foreground `slamjac generate` has.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("jobs", [1, 2])
def test_ctrl_c_during_a_real_run(copy_of_generated, jobs):
    # A real process, Ctrl-C delivered to its whole process group (as a terminal does)
    # while it derives (the largest family, --no-cache: seconds of work even when the
    # session's cache holds it, so it is still running):
    # exit 130, one line, the folder untouched, no staging folder left.
    add_user_files(copy_of_generated)
    before = tree(copy_of_generated)
    proc = subprocess.Popen([sys.executable, "-m", "derive", "generate", "--only", LARGEST, "--no-cache",
                             "-j", str(jobs), "--out", str(copy_of_generated)], cwd=REPO, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_default_sigint)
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


def test_a_user_file_where_slamjac_would_write_is_refused(copy_of_generated, monkeypatch):
    # A file the marker does not list, at the path of a file the run would write (a family
    # the folder does not have yet): refused, one line naming it, nothing written.
    monkeypatch.setattr(pipeline, "build_outputs", _fake_outputs)
    _without_family(copy_of_generated, SMALLEST)
    mine = copy_of_generated / pipeline.PY_ROOT / f"{SMALLEST}.py"
    mine.write_text("# my own module of that name\n", encoding="utf-8")
    before = tree(copy_of_generated)
    for only in ([SMALLEST], None):
        with pytest.raises(output.PipelineError, match=rf"refusing to overwrite .*{SMALLEST}\.py: slamjac did not write it"):
            pipeline.generate(copy_of_generated, only)
        assert tree(copy_of_generated) == before
        assert leftovers(copy_of_generated) == []


def test_the_folder_is_read_through_its_marker(tmp_path):
    # previous_output: a new or empty folder is fine; a non-empty one needs the marker,
    # whose list decides what is the user's (the marker, __pycache__ are not)
    assert output.previous_output(tmp_path / "new").written == set()
    assert output.previous_output(tmp_path).user_entries == []
    (tmp_path / "a.txt").write_text("a", encoding="utf-8")
    with pytest.raises(output.PipelineError, match="not a slamjac output folder"):
        output.previous_output(tmp_path)
    (tmp_path / "sub" / "__pycache__").mkdir(parents=True)
    (tmp_path / "sub" / "__pycache__" / "m.pyc").write_bytes(b"")
    (tmp_path / "sub" / "b.txt").write_text("b", encoding="utf-8")
    (tmp_path / "sub" / "c.txt").write_text("c", encoding="utf-8")
    (tmp_path / ".slamjac-output").write_text(output.marker_text({Path("sub/b.txt")}), encoding="utf-8")
    found = output.previous_output(tmp_path)
    assert found.written == {Path("sub/b.txt")}
    assert found.user_entries == [Path("a.txt"), Path("sub/c.txt")]
