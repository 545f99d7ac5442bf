"""`slamjac verify` (derive/verify/): it passes on the project's kernels, fails on a broken
one naming the kernel and the Jacobian, its samplers respect their kinds and domains, and bad
arguments get one line and exit 2.

The table is checked row by row on two cheap families (reprojection, quaternion), and every
family of generated/ must pass at the default 20 samples (~3 s of CPU; measured with 200
samples × seeds 0–2: worst error/tolerance 0.21). The C++ tests use the quaternion family
(one header: two compiles).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from derive import cli
from derive.errors import families
from derive.kernel import Input, KernelSpec, let
from derive.spec import SpecError
from derive.verify import cpp, run, samplers
from derive.verify.domain import compile_domain

REPO = Path(__file__).resolve().parents[1]
GENERATED = REPO / "generated"


def verify(capsys, *args):
    rc = cli.main(["verify", *args])
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


# --- it passes, and says so per kernel and Jacobian ----------------------------------------
def test_verify_passes_on_project_families(capsys):
    rc, out, err = verify(capsys, "--family", "reprojection", "quaternion", "--out", str(GENERATED))
    assert rc == 0, out + err
    rows = [line.split() for line in out.splitlines()[1:] if line and not line.startswith("slamjac")]
    expected = {(s.name, j.name) for f in ("reprojection", "quaternion")
                for s in families()[f].KERNELS for j in s.jacobians}
    assert {(r[0], r[1]) for r in rows} == expected
    linearized = {k["name"] for k in json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))
                  if k.get("linearizations")}
    assert {r[0] for r in rows} & linearized and {r[0] for r in rows} - linearized
    for r in rows:
        ratio = float(r[4])
        lin = "ok" if r[0] in linearized else "-"
        assert 0 < ratio <= 1.0 and r[5] == "20" and r[6:10] == ["ok", "ok", lin, "-"] and r[10] == "pass", r
    assert "FAIL" not in out
    assert "4 kernels of reprojection, quaternion passed" in out


def test_verify_passes_on_every_family(capsys):
    # every family of the folder (no --family): ~3 s of CPU for all 24 kernels
    rc, out, err = verify(capsys, "--out", str(GENERATED))
    assert rc == 0, out + err
    listed = {line.split()[0] for line in out.splitlines()[1:] if line and not line.startswith("slamjac")}
    assert listed == {k["name"] for k in json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))}


def test_kernels_without_jacobians_are_listed(capsys):
    # relative_pose's Se3Exp has value outputs only: a row "(none)", still batched/float32 checked
    fam = families()["relative_pose"]

    class Only:
        FAMILY = fam.FAMILY
        KERNELS = tuple(k for k in fam.KERNELS if k.name == "Se3Exp")

    (result,) = run.verify_family(Only, GENERATED, samples=5)
    assert result.jacobians == [] and result.ok
    assert result.checks["batched"] == "ok" and result.checks["float32"] == "ok"
    row = run.render_table([result]).splitlines()[1].split()
    assert row[:2] == ["Se3Exp", "(none)"] and row[-1] == "pass"


# --- it fails on a broken kernel ----------------------------------------------------------
def _linearization_case(samples=8):
    fam = families()["reprojection"]
    spec = next(k for k in fam.KERNELS if k.name == "ReprojectionErrorSe3Left")
    meta = next(k for k in run.read_listing(GENERATED) if k["name"] == spec.name)
    functions = {meta["name"]: run.kernel_function(GENERATED, meta)}
    functions.update({lin["name"]: run.kernel_function(GENERATED, dict(meta, python_function=lin["python_function"]))
                      for lin in meta["linearizations"]})
    inputs = run.draw(spec, samples, np.random.default_rng(3), compile_domain(spec))
    _, S = run.check_jacobians(functions[meta["name"]], meta, inputs)
    return meta, functions, inputs, S


def _broken(fn, lin, output, factor):
    names = [o["name"] for o in lin["outputs"]]

    def wrapped(*args, **kwargs):
        out = [None if o is None else np.array(o, copy=True) for o in fn(*args, **kwargs)]
        block = out[names.index(output)]
        block.reshape(block.shape[0], -1)[0, 0] *= factor        # one entry of sample 0
        return tuple(out)
    return wrapped


def test_verify_checks_the_linearizations(monkeypatch):
    meta, functions, inputs, S = _linearization_case()
    assert run.check_linearizations(meta, functions, inputs, S, np.random.default_rng(0)) == "ok"
    sqrt_info = next(lin for lin in meta["linearizations"] if lin["weight"] == "sqrt_info")
    for output in ("H_pose_point", "g_point", "cost"):   # (the FD part: the last form)
        broken = dict(functions, **{sqrt_info["name"]: _broken(functions[sqrt_info["name"]], sqrt_info,
                                                               output, 1 + 1e-9)})
        verdict = run.check_linearizations(meta, broken, inputs, S, np.random.default_rng(0))
        assert verdict.startswith(f"{sqrt_info['name']}.{output} differs from the product"), verdict
    # the finite-difference part on its own (the products' check switched off): g off by 1e-4
    monkeypatch.setattr(run, "LINEARIZATION_RTOL", 1.0)
    broken = dict(functions, **{sqrt_info["name"]: _broken(functions[sqrt_info["name"]], sqrt_info,
                                                           "g_pose", 1 + 1e-4)})
    verdict = run.check_linearizations(meta, broken, inputs, S, np.random.default_rng(0))
    assert verdict.startswith(f"{sqrt_info['name']}.g_pose[0] sample 0") and "finite difference of the cost" in verdict, verdict
    # and a lower triangle one ulp off its upper
    def asymmetric(*args, **kwargs):
        out = list(functions[sqrt_info["name"]](*args, **kwargs))
        H = np.array(out[[o["name"] for o in sqrt_info["outputs"]].index("H_pose_pose")], copy=True)
        H[0, 1, 0] = np.nextafter(H[0, 1, 0], np.inf)
        out[[o["name"] for o in sqrt_info["outputs"]].index("H_pose_pose")] = H
        return tuple(out)
    verdict = run.check_linearizations(meta, dict(functions, **{sqrt_info["name"]: asymmetric}), inputs, S,
                                       np.random.default_rng(0))
    assert verdict == f"{sqrt_info['name']}.H_pose_pose is not exactly symmetric", verdict



def _copy_output(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    (out / "python").mkdir(parents=True)
    shutil.copytree(GENERATED / "python" / "slamjac_kernels", out / "python" / "slamjac_kernels")
    shutil.copy(GENERATED / "kernels.json", out / "kernels.json")
    return out


def _flip(module: Path, chunk: str, jacobian: str, entry: tuple[int, int]) -> None:
    """Negate entry J[i, j] of one kernel's generated NumPy code, right after it is written."""
    lines = module.read_text(encoding="utf-8").splitlines(keepends=True)
    start = next(k for k, line in enumerate(lines) if line.startswith(f"def {chunk}("))
    target = f"{jacobian}[..., {entry[0]}, {entry[1]}]"
    k = next(k for k in range(start, len(lines)) if target in lines[k])
    while lines[k].count("(") > lines[k].count(")") or not lines[k].rstrip().endswith(")"):
        k += 1                                   # the end of a statement over several lines
    indent = lines[k][:len(lines[k]) - len(lines[k].lstrip())]
    lines.insert(k + 1, f"{indent}{target} = -{target}\n")
    module.write_text("".join(lines), encoding="utf-8")


def test_verify_fails_on_a_flipped_jacobian_entry(capsys, tmp_path):
    out = _copy_output(tmp_path)
    _flip(out / "python" / "slamjac_kernels" / "reprojection.py", "_reprojection_error_se3_left_chunk",
          "J_pose", (1, 2))
    rc, text, err = verify(capsys, "--family", "reprojection", "--out", str(out))
    assert rc == 1, text + err
    failing = [line.split()[:2] for line in text.splitlines()[1:] if line.rstrip().endswith("FAIL")]
    # J_pose, and the kernel's linearization (its rows: lin FAIL) no longer matches its J
    assert failing == [["ReprojectionErrorSe3Left", "J_pose"], ["ReprojectionErrorSe3Left", "J_point"]]
    assert "FAIL ReprojectionErrorSe3Left J_pose[1,2]" in text
    assert "FAIL ReprojectionErrorSe3Left linearization: ReprojectionErrorSe3LeftLinearization." in text
    assert "differs from the product of the kernel's own e and J" in text
    assert "1 of 3 kernels FAILED (ReprojectionErrorSe3Left)" in text


def test_checks_fail_under_mutation():
    # batched ≠ per-sample, and float32 inputs answered in float64 or too coarsely
    fam = families()["quaternion"]
    spec = fam.KERNELS[0]
    meta = next(k for k in json.loads((GENERATED / "kernels.json").read_text()) if k["name"] == spec.name)
    fn = run.kernel_function(GENERATED, meta)
    x = run.draw(spec, 6, np.random.default_rng(0))
    assert run.check_batched(fn, meta, x) == "ok"
    S = np.ones(6)
    assert run.check_float32(fn, meta, x, S) == "ok"

    def batch_dependent(q, X, **kw):
        out = list(fn(q, X, **kw))
        if np.ndim(X) == 2:                     # only the batched call is off
            out[0] = out[0] + 1e-9 * np.arange(len(X))[:, None]
        return tuple(out)

    assert "alone differs" in run.check_batched(batch_dependent, meta, x)

    def widened(q, X, **kw):
        return tuple(None if o is None else np.asarray(o, dtype=np.float64) for o in fn(q, X, **kw))

    assert "gave float64" in run.check_float32(widened, meta, x, S)

    def coarse(q, X, **kw):
        return tuple(o if o is None or o.dtype != np.float32 else (o * (1 + 1e-3)).astype(o.dtype)
                     for o in fn(q, X, **kw))

    assert "float32 off by" in run.check_float32(coarse, meta, x, S)


# --- samplers ---------------------------------------------------------------------------------
def test_rotation_sampler_gives_proper_rotations_with_special_angles():
    R = samplers.sample_input("rotation", (3, 3), 50, np.random.default_rng(3))
    assert R.shape == (50, 3, 3)
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert err < 1e-14
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-14)
    angles = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert angles[0] == 0.0 and abs(angles[4] - 1.0) < 1e-12 and angles.max() > 2.5


def test_quaternion_sampler_gives_unit_quaternions_of_both_signs():
    q = samplers.sample_input("quaternion", (4,), 200, np.random.default_rng(4))
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-15
    assert list(q[0]) == [1.0, 0.0, 0.0, 0.0]
    assert (q[:, 0] < 0).any() and (q[:, 0] > 0).any()


@pytest.mark.parametrize("kind,shape,domain,check", [
    ("vector", (3,), (-0.5, 0.25), lambda v: (v >= -0.5).all() and (v <= 0.25).all() and v.min() < -0.4),
    ("vector", (3,), None, lambda v: (np.abs(v) <= 2).all() and np.abs(v).max() > 1.8),
    ("scalar", (), "positive", lambda v: v.shape == (300,) and (v >= 0.1).all() and (v <= 10).all()
     and v.min() < 0.2 and v.max() > 5),
    ("vector", (2,), "unit", lambda v: np.abs(np.linalg.norm(v, axis=1) - 1).max() < 1e-15),
    ("matrix", (15, 15), None, lambda v: v.shape == (300, 15, 15) and abs(v.std() - 1) < 0.05),
    ("intrinsics", (4,), None, lambda v: (v[:, :2] >= 300).all() and (v[:, :2] <= 1200).all()
     and (v[:, 2] >= 200).all() and (v[:, 3] <= 500).all()),
])
def test_samplers_respect_kind_and_bounds(kind, shape, domain, check):
    v = samplers.sample_input(kind, shape, 300, np.random.default_rng(5), domain)
    assert v.shape == (300, *shape) and v.dtype == np.float64
    assert check(v)


def test_samplers_are_deterministic_per_seed():
    spec = families()["reprojection"].KERNELS[0]
    a = run.draw(spec, 10, np.random.default_rng([0, 1]), compile_domain(spec))
    b = run.draw(spec, 10, np.random.default_rng([0, 1]), compile_domain(spec))
    c = run.draw(spec, 10, np.random.default_rng([1, 1]), compile_domain(spec))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["X"], c["X"])


def test_declared_domain_is_met_by_every_sample():
    # reprojection declares Z' = (R·X + t)_z > 0.1; the generic X, t ∈ [-2, 2]³ put about half
    # the points behind the camera, so the rejection sampling must be doing the work
    spec = families()["reprojection"].KERNELS[0]
    mask = compile_domain(spec)
    raw = samplers.sample_inputs(spec.inputs, 400, np.random.default_rng(6))
    depth = np.einsum("nij,nj->ni", raw["R"], raw["X"])[:, 2] + raw["t"][:, 2]
    assert np.array_equal(mask(raw), depth > 0.1)
    assert 0.2 < (depth > 0.1).mean() < 0.8
    x = run.draw(spec, 100, np.random.default_rng(7), mask)
    depth = np.einsum("nij,nj->ni", x["R"], x["X"])[:, 2] + x["t"][:, 2]
    assert len(depth) == 100 and (depth > 0.1).all()


def _spec(domain=(), inputs=None):
    def residual(X):
        Y = let("Y", 2 * X)
        return Y
    return KernelSpec(name="Twice", family="test", summary="", conventions="", section="1", equations=(),
                      inputs=inputs or (Input("X", "vector", (3,), "x"),), residual=residual,
                      residual_name="Y", jacobians=(), domain=domain)


def test_domain_conditions_text_and_function():
    x = {"X": np.array([[0.1, 0, 0], [0.3, 0, 0], [-1, 0, 0]])}
    assert list(compile_domain(_spec(("Y[0] > 0.5",)))(x)) == [False, True, False]
    assert list(compile_domain(_spec((lambda v: v["Y"][0] < 0,)))(x)) == [False, False, True]
    assert list(compile_domain(_spec(("Y[0] > 0.5", "X[0] < 0.2")))(x)) == [False, False, False]


@pytest.mark.parametrize("cond,message", [
    ("Z > 1", "names unknown Z"),
    ("Y[0] +", "is invalid"),
    ("Y[0] + 1", "is not a relation"),
])
def test_bad_domain_conditions_name_the_kernel(cond, message):
    with pytest.raises(SpecError, match=rf"kernel Twice: domain condition .*{message}"):
        compile_domain(_spec((cond,)))


@pytest.mark.parametrize("domain", ["posittive", (3, 1), "unit"])
def test_bad_input_domains_are_spec_errors(domain):
    from derive.kernel import _validate
    inputs = (Input("X", "vector", (3,), "x", domain=domain), Input("s", "scalar", (), "s", domain=domain))
    with pytest.raises(SpecError, match=r"kernel Twice: input [Xs]: "):
        _validate(_spec(inputs=inputs))


def test_unmet_domain_is_a_verify_error():
    spec = _spec(("Y[0] > 100",))
    with pytest.raises(run.VerifyError, match=r"kernel Twice: only 0 of \d+ samples met its domain \(Y\[0\] > 100\)"):
        run.draw(spec, 5, np.random.default_rng(0), compile_domain(spec))


# --- bad arguments: one line, exit 2 ------------------------------------------------------
@pytest.mark.parametrize("args,message", [
    (["--family", "nosuch"], "--family nosuch: not a project family"),
    (["--samples", "1"], "invalid sample count 1"),
    (["--samples", "many"], "invalid sample count 'many'"),
    (["--seed", "-3"], "invalid seed"),
    (["--out", "{missing}"], "kernels.json not found"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    args = [a.replace("{missing}", str(tmp_path / "nothing")) for a in args]
    if "--out" not in args:
        args += ["--out", str(GENERATED)]
    proc = subprocess.run([sys.executable, "-m", "derive", "verify", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("slamjac: error:") and message in lines[0], proc.stderr


# --- C++ -----------------------------------------------------------------------------------------
needs_cpp = pytest.mark.skipif(cpp.find_compiler() is None or cpp.eigen_include() is None,
                               reason="no C++ compiler or Eigen")


@needs_cpp
def test_cpp_checks_pass_and_catch_a_broken_header(capsys, tmp_path):
    rc, out, err = verify(capsys, "--family", "quaternion", "--out", str(GENERATED), "--cpp")
    assert rc == 0, out + err
    assert out.splitlines()[1].split()[9] == "ok"          # the C++ column
    # the same header with one Jacobian entry's sign flipped: compiles, but C++ ≠ NumPy
    broken = _copy_output(tmp_path)
    shutil.copytree(GENERATED / "cpp", broken / "cpp")
    header = broken / "cpp" / "include" / "slamjac" / "quaternion" / "quaternion_rotate_point.h"
    text = header.read_text(encoding="utf-8")
    marker = "(*J_X)(0, 1) = "
    assert text.count(marker) == 1, "the header's form changed: update the mutation"
    header.write_text(text.replace(marker, marker + "-"), encoding="utf-8")
    rc, out, err = verify(capsys, "--family", "quaternion", "--out", str(broken), "--cpp")
    assert rc == 1, out + err
    assert "FAIL QuaternionRotatePoint C++: J_X: C++ differs from NumPy" in out


@needs_cpp
def test_cpp_header_that_needs_another_include_fails_alone(capsys, tmp_path):
    # The driver includes <Eigen/Geometry> itself, so only the header compiled alone notices
    # that the header no longer does.
    broken = _copy_output(tmp_path)
    shutil.copytree(GENERATED / "cpp", broken / "cpp")
    header = broken / "cpp" / "include" / "slamjac" / "quaternion" / "quaternion_rotate_point.h"
    text = header.read_text(encoding="utf-8")
    assert text.count("#include <Eigen/Geometry>\n") == 1
    header.write_text(text.replace("#include <Eigen/Geometry>\n", ""), encoding="utf-8")
    rc, out, err = verify(capsys, "--family", "quaternion", "--out", str(broken), "--cpp")
    assert rc == 1, out + err
    assert ("FAIL QuaternionRotatePoint C++: header slamjac/quaternion/quaternion_rotate_point.h "
            "does not compile alone") in out


def test_cpp_without_a_compiler_is_skipped_and_said(capsys, monkeypatch):
    monkeypatch.setattr(cpp, "find_compiler", lambda: None)
    rc, out, err = verify(capsys, "--family", "quaternion", "--out", str(GENERATED), "--cpp")
    assert rc == 0, out + err
    assert out.splitlines()[1].split()[9] == "skip"
    assert err.strip() == ("slamjac verify: C++ checks skipped: no C++ compiler found "
                           "(set CXX, or install g++ or clang++)")
