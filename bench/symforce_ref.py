"""SymForce 0.12 generating the same outputs as our kernels: op counts and Python speed.

Run by bench/run.py in bench/.venv (SymForce pins nothing of the main environment):
    symforce_ref.py --out symforce.json --work DIR

For each kernel SymForce is compared on, the same residual is written with SymForce's symbolic
types from the same inputs (rotation matrices, vectors, intrinsics), and SymForce differentiates
it with respect to the same perturbation δ at δ = 0: x ⊞ δ enters to first order (Exp(δ) =
I + [δ]×, J_l(δ)·δv = δv), which has exactly the derivative of the kernel's retraction at δ = 0
and is the cheapest form to hand SymForce. Log is SymForce's own (Rot3.from_rotation_matrix,
Rot3.to_tangent, Pose3_SE3.to_tangent: branch-free, with SymForce's epsilon). Then:
  ops                 SymForce's CSE output (sf.cse, as its code generator runs it), counted by
                      our counter (derive/codegen/opcount.py count_expr, loaded from its file)
  symforce_total_ops  SymForce's own count of the code it prints (SymPy count_ops rules)
  python_ns           SymForce's generated Python function (PythonConfig), one call on one
                      point, best of 5 timeit repeats
  check               SymForce's generated Python against our generated NumPy kernel at 20
                      random valid points from the FD tests' samplers (max difference relative to
                      max(1, |ours|); must be small, or the two do not compute the same outputs
                      and the comparison is void); points where SymForce's code divides by zero
                      (its branch-free Log at some exact rotations) are counted, not compared
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import timeit
from pathlib import Path

import numpy as np
import symforce

symforce.set_epsilon_to_symbol()
import sympy  # noqa: E402
import symforce.symbolic as sf  # noqa: E402
from symforce import codegen  # noqa: E402
from symforce.codegen import codegen_util  # noqa: E402
from symforce.geo.unsupported import Pose3_SE3  # noqa: E402
from symforce.values import Values  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "generated" / "python"))


def load_counter():
    spec = importlib.util.spec_from_file_location("slamjac_opcount", ROOT / "derive" / "codegen" / "opcount.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.count_expr


count_expr = load_counter()


# --------------------------------------------------------------------------- building blocks

def first_order_left(R, t, d):
    """Exp(δξ)·T to first order: R ← (I + [δω]×)·R, t ← (I + [δω]×)·t + δv."""
    W = sf.Matrix33.eye() + sf.Rot3.hat([d[0], d[1], d[2]])
    return W * R, W * t + sf.V3(d[3], d[4], d[5])


def first_order_right(R, t, d):
    """T·Exp(δξ) to first order: R ← R·(I + [δω]×), t ← t + R·δv."""
    W = sf.Matrix33.eye() + sf.Rot3.hat([d[0], d[1], d[2]])
    return R * W, t + R * sf.V3(d[3], d[4], d[5])


def at_zero(expr, d):
    return expr.subs({x: 0 for x in d})


def jac_at_zero(e, d):
    return at_zero(e.jacobian(d), d)


# --------------------------------------------------------------------------- the residuals

def reprojection_se3_left():
    R, t, X = sf.Matrix33.symbolic("R"), sf.V3.symbolic("t"), sf.V3.symbolic("X")
    p, K, d = sf.V2.symbolic("p"), sf.V4.symbolic("intrinsics"), sf.V6.symbolic("d")
    Rp, tp = first_order_left(R, t, d)
    Xc = Rp * X + tp
    e = p - sf.V2(K[0] * Xc[0] / Xc[2] + K[2], K[1] * Xc[1] / Xc[2] + K[3])
    inputs = Values(R=R, t=t, X=X, p=p, intrinsics=K)
    outputs = Values(e=at_zero(e, d), J_pose=jac_at_zero(e, d), J_point=at_zero(e.jacobian(X), d))
    return inputs, outputs


def _warp(d):
    R, t, p1 = sf.Matrix33.symbolic("R"), sf.V3.symbolic("t"), sf.V2.symbolic("p1")
    rho, K = sf.Symbol("rho"), sf.V4.symbolic("intrinsics")
    ray = sf.V3((p1[0] - K[2]) / K[0], (p1[1] - K[3]) / K[1], 1)
    W = sf.Matrix33.eye() + sf.Rot3.hat([d[0], d[1], d[2]])
    Xs = W * (R * ray + rho * t) + rho * sf.V3(d[3], d[4], d[5])   # ρ·(Exp(δξ)·T·X), X = ray/ρ
    p2 = sf.V2(K[0] * Xs[0] / Xs[2] + K[2], K[1] * Xs[1] / Xs[2] + K[3])
    return (R, t, p1, rho, K), p2


def host_to_target_warp():
    d = sf.V6.symbolic("d")
    (R, t, p1, rho, K), p2 = _warp(d)
    inputs = Values(R=R, t=t, p1=p1, rho=rho, intrinsics=K)
    outputs = Values(p2=at_zero(p2, d), J_pose=jac_at_zero(p2, d),
                     J_rho=at_zero(p2.jacobian(sf.V1(rho)), d), J_intrinsics=at_zero(p2.jacobian(K), d))
    return inputs, outputs


def photometric_error():
    """e = I1 − I2, Jacobians −∇I2·∂p2 (the kernel's local linear image model)."""
    d = sf.V6.symbolic("d")
    (R, t, p1, rho, K), p2 = _warp(d)
    I1, I2, g = sf.Symbol("I1"), sf.Symbol("I2"), sf.V2.symbolic("grad_I2")
    lin = sf.V1(I1 - I2 - (g.T * p2)[0])    # + g·p2₀, a constant that drops out of every Jacobian
    inputs = Values(R=R, t=t, p1=p1, rho=rho, intrinsics=K, I1=I1, I2=I2, grad_I2=g)
    outputs = Values(e=sf.V1(I1 - I2), J_pose=jac_at_zero(lin, d),
                     J_rho=at_zero(lin.jacobian(sf.V1(rho)), d), J_intrinsics=at_zero(lin.jacobian(K), d))
    return inputs, outputs


def _relative_pose(plus):
    Ri, ti = sf.Matrix33.symbolic("R_i"), sf.V3.symbolic("t_i")
    Rj, tj = sf.Matrix33.symbolic("R_j"), sf.V3.symbolic("t_j")
    Rz, tz = sf.Matrix33.symbolic("R_ij"), sf.V3.symbolic("t_ij")
    di, dj = sf.V6.symbolic("di"), sf.V6.symbolic("dj")
    Rip, tip = plus(Ri, ti, di)
    Rjp, tjp = plus(Rj, tj, dj)
    RE = Rz.T * (Rip.T * Rjp)
    tE = Rz.T * (Rip.T * (tjp - tip) - tz)
    e = sf.V6(Pose3_SE3(R=sf.Rot3.from_rotation_matrix(RE), t=tE).to_tangent())
    zero = {x: 0 for x in list(di) + list(dj)}
    inputs = Values(R_i=Ri, t_i=ti, R_j=Rj, t_j=tj, R_ij=Rz, t_ij=tz)
    outputs = Values(e=e.subs(zero), J_i=e.jacobian(di).subs(zero), J_j=e.jacobian(dj).subs(zero))
    return inputs, outputs


COMPARED = {
    "ReprojectionErrorSe3Left": (reprojection_se3_left, "e, J_pose (2×6, T ← Exp(δξ)·T), J_point"),
    "HostToTargetWarp": (host_to_target_warp, "p2, J_pose, J_rho, J_intrinsics"),
    "PhotometricError": (photometric_error, "e, J_pose (photometric pose Jacobian), J_rho, J_intrinsics"),
    "RelativePoseErrorSe3Left": (lambda: _relative_pose(first_order_left),
                                 "between factor: e = Log(z⁻¹x_i⁻¹x_j) (SE(3) Log), J_i, J_j, left"),
    "RelativePoseErrorSe3Right": (lambda: _relative_pose(first_order_right),
                                  "between factor: e = Log(z⁻¹x_i⁻¹x_j), J_i, J_j, right"),
}


# --------------------------------------------------------------------------- measuring

def our_count(outputs: Values) -> int:
    exprs = [x for v in outputs.values() for x in sf.M(v).to_flat_list()]
    temps, reduced = sf.cse(exprs, symbols=(sf.Symbol(f"_tmp{i}") for i in range(10 ** 6)))
    return (sum(count_expr(sympy.S(e)) for _, e in temps) +
            sum(count_expr(sympy.S(e)) for e in reduced))


EPSILON = 2.220446049250313e-15   # SymForce's default numeric epsilon (sym::kDefaultEpsilon)


def best_ns(fn, repeats=5) -> float:
    timer = timeit.Timer(fn)
    number = 1
    while timer.timeit(number) < 0.1 and number < 1 << 20:
        number *= 4
    return min(timer.repeat(repeats, number)) / number * 1e9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--work", type=Path, required=True, help="folder for SymForce's generated code")
    ap.add_argument("--kernels", nargs="*")
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    listing = {k["name"]: k for k in json.loads((ROOT / "generated" / "kernels.json").read_text())}
    rng = np.random.default_rng(11)
    results = {"symforce": symforce.__version__, "kernels": {}}
    for name, (build, what) in COMPARED.items():
        if args.kernels and name not in args.kernels:
            continue
        inputs, outputs = build()
        inputs["epsilon"] = sf.epsilon()   # SymForce's way of keeping Log finite at θ = 0
        entry = {"what": what, "ops": our_count(outputs)}
        fname = "sf_" + listing[name]["python_function"]
        cg = codegen.Codegen(inputs=inputs, outputs=outputs, config=codegen.PythonConfig(), name=fname)
        entry["symforce_total_ops"] = cg.total_ops()
        gen = cg.generate_function(output_dir=args.work / fname, skip_directory_nesting=True)
        pyfile = next(Path(gen.function_dir).glob(f"{fname}.py"))
        spec = importlib.util.spec_from_file_location(fname, pyfile)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        sf_fn = getattr(mod, fname)
        # The same valid inputs as the FD tests, one point at a time.
        meta = listing[name]
        sampler = importlib.import_module(f"py_tests.families.{meta['family']}")
        ours = getattr(importlib.import_module(meta["python_module"]), meta["python_function"])
        sample = sampler.sample(meta, 20, rng)
        order = [i["name"] for i in meta["inputs"]]
        worst, failed, good = 0.0, 0, None
        for k in range(20):
            point = [np.asarray(sample[n][k], dtype=np.float64) for n in order]
            mine = ours(*point)
            try:
                theirs = sf_fn(*point, EPSILON)
            except ZeroDivisionError:      # SymForce's branch-free Log at some exact rotations
                failed += 1
                continue
            good = point if good is None else good
            theirs = theirs if isinstance(theirs, tuple) else (theirs,)
            for a, b in zip(mine, theirs):
                a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
                worst = max(worst, float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(a))))))
        entry["check_max_rel_diff"] = worst
        entry["check_points"] = 20 - failed
        entry["symforce_failed_points"] = failed
        entry["python_ns"] = best_ns(lambda: sf_fn(*good, EPSILON))
        results["kernels"][name] = entry
        print(f"{name}: SymForce {entry['ops']} ops (its own count {entry['symforce_total_ops']}), "
              f"Python {entry['python_ns'] / 1000:.1f} µs/call, check {worst:.2g} on {20 - failed} points", file=sys.stderr)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
