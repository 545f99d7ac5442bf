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


# --------------------------------------------------------------------------- camera models
#
# SymForce 0.12's camera calibrations (symforce/cam), each against ours where it computes the
# same function of the same inputs:
#   SphericalCameraCal      Kannala-Brandt: r(θ) = θ + d0·θ³ + d1·θ⁵ + d2·θ⁷ + d3·θ⁹ of θ = atan2(|xy|, z),
#                           plus two tangential terms (p0, p1) and a clamp θ ≤ critical_theta.
#                           With p0 = p1 = 0 and critical_theta = π/2 (the clamp never acts for
#                           z > 0, our domain) it is OpenCV's fisheye model, our ProjectEquidistant
#                           (d = [k1..k4]): compared.
#   DoubleSphereCameraCal   Usenko et al.'s double sphere, storage [fx, fy, cx, cy, ξ, α]: our
#                           ProjectDoubleSphere; compared. Its is_valid (a 0/1 indicator) stands in
#                           for our validity value z + w2·d1 (both tell the model's domain; the
#                           check compares every other output).
#   PolynomialCameraCal     radial only, pixel = f·(1 + k1·r² + k2·r⁴ + k3·r⁶)·[x/z, y/z] + c:
#                           no tangential terms, so not our ProjectRadtan (whose J_distortion has the
#                           p1, p2 columns and whose pixel depends on them): not compared.
#   ATANCameraCal           the FOV model (Devernay–Faugeras, r_d = atan(2r·tan(ω/2))/ω): no kernel
#                           of ours computes it: not compared.
#   LinearCameraCal         the pinhole: already inside ReprojectionErrorSe3Left's row (written
#                           out, the same arithmetic); slamjac has no stand-alone pinhole projection.

def project_equidistant():
    X, K, k = sf.V3.symbolic("X_c"), sf.V4.symbolic("intrinsics"), sf.V4.symbolic("distortion")
    cal = sf.SphericalCameraCal(focal_length=(K[0], K[1]), principal_point=(K[2], K[3]),
                                distortion_coeffs=(k[0], k[1], k[2], k[3], 0, 0), critical_theta=sf.pi / 2)
    pixel, _ = cal.pixel_from_camera_point(X, epsilon=sf.epsilon())
    inputs = Values(X_c=X, intrinsics=K, distortion=k)
    outputs = Values(pixel=pixel, J_point=pixel.jacobian(X), J_intrinsics=pixel.jacobian(K),
                     J_distortion=pixel.jacobian(k))
    return inputs, outputs


def project_double_sphere():
    X, K, k = sf.V3.symbolic("X_c"), sf.V4.symbolic("intrinsics"), sf.V2.symbolic("distortion")
    cal = sf.DoubleSphereCameraCal(focal_length=(K[0], K[1]), principal_point=(K[2], K[3]),
                                   xi=k[0], alpha=k[1])
    pixel, is_valid = cal.pixel_from_camera_point(X, epsilon=sf.epsilon())
    inputs = Values(X_c=X, intrinsics=K, distortion=k)
    outputs = Values(pixel=pixel, is_valid=sf.V1(is_valid), J_point=pixel.jacobian(X),
                     J_intrinsics=pixel.jacobian(K), J_distortion=pixel.jacobian(k))
    return inputs, outputs


# Outputs (by position in our kernel's return tuple) that the check does not compare: the two
# sides compute them differently by design (said where the residual is written).
UNCHECKED = {"ProjectDoubleSphere": {1}}


# --------------------------------------------------------------------------- IMU (notes §7)
#
# The same outputs as our ImuError and ImuPreintegrationStep, written in SymForce from the same
# inputs ([w, x, y, z] quaternions as 4-vectors, sf.Quaternion for the products, Rot3 for the
# rotation matrix and Exp) and differentiated by SymForce. Exp is SymForce's
# Rot3.from_tangent (branch-free: θ = sqrt(|φ|² + ε²)). The local update q ← q ⊗ Exp(δθ)
# enters to first order, q ⊗ [1, δθ/2] (the same derivative at δ = 0, as eq 172 says).
# SymForce's own IMU code computes different outputs (imu_native_counts); its counts are
# reported beside the comparison, not as it.

def _quat(v):
    """[w, x, y, z] 4-vector → sf.Quaternion."""
    return sf.Quaternion(xyz=sf.V3(v[1], v[2], v[3]), w=v[0])


def _first_order_local(q, d):
    """q ⊗ Exp(δθ) to first order: q ⊗ [1, δθ/2]."""
    return q * sf.Quaternion(xyz=sf.V3(d[0], d[1], d[2]) / 2, w=1)


def _rotation(q):
    return sf.Rot3(q).to_rotation_matrix()


def _vec(n, name):
    return sf.Matrix([sf.Symbol(f"{name}{i}") for i in range(n)])


def imu_error():
    """e of eq 174 with the bias correction (our ImuError), Jacobians for p ← p + δp,
    q ← q ⊗ Exp(δθ), v and b additive."""
    V3, M33 = sf.V3.symbolic, sf.M33.symbolic
    names = ["p_i", "q_i", "v_i", "ba_i", "bg_i", "p_j", "q_j", "v_j", "ba_j", "bg_j", "alpha", "beta",
             "gamma", "ba_lin", "bg_lin", "J_alpha_ba", "J_alpha_bg", "J_beta_ba", "J_beta_bg", "J_gamma_bg",
             "delta_t", "gravity"]
    x = {n: (sf.V4.symbolic(n) if n in ("q_i", "q_j", "gamma") else M33(n) if n.startswith("J_")
             else sf.Symbol(n) if n == "delta_t" else V3(n)) for n in names}
    dpi, dsi, dpj, dsj = _vec(6, "dpi"), _vec(9, "dsi"), _vec(6, "dpj"), _vec(9, "dsj")
    blk = lambda v, k: sf.V3(v[k], v[k + 1], v[k + 2])                 # noqa: E731
    p_i, q_i = x["p_i"] + blk(dpi, 0), _first_order_local(_quat(x["q_i"]), blk(dpi, 3))
    p_j, q_j = x["p_j"] + blk(dpj, 0), _first_order_local(_quat(x["q_j"]), blk(dpj, 3))
    v_i, ba_i, bg_i = x["v_i"] + blk(dsi, 0), x["ba_i"] + blk(dsi, 3), x["bg_i"] + blk(dsi, 6)
    v_j, ba_j, bg_j = x["v_j"] + blk(dsj, 0), x["ba_j"] + blk(dsj, 3), x["bg_j"] + blk(dsj, 6)
    dba, dbg = ba_i - x["ba_lin"], bg_i - x["bg_lin"]
    alpha_c = x["alpha"] + x["J_alpha_ba"] * dba + x["J_alpha_bg"] * dbg
    beta_c = x["beta"] + x["J_beta_ba"] * dba + x["J_beta_bg"] * dbg
    gamma_c = _quat(x["gamma"]) * sf.Rot3.from_tangent(x["J_gamma_bg"] * dbg, sf.epsilon()).q
    RiT = _rotation(q_i).T
    dt, g = x["delta_t"], x["gravity"]
    E = gamma_c.conj() * (q_i.conj() * q_j)
    e = sf.Matrix.block_matrix([[RiT * (p_j - p_i - v_i * dt + g * (dt * dt / 2)) - alpha_c],
                                [2 * sf.V3(E.x, E.y, E.z)],
                                [RiT * (v_j - v_i + g * dt) - beta_c],
                                [ba_j - ba_i], [bg_j - bg_i]])
    zero = {d: 0 for v in (dpi, dsi, dpj, dsj) for d in v}
    outputs = Values(e=e.subs(zero), J_pose_i=e.jacobian(dpi).subs(zero), J_speed_bias_i=e.jacobian(dsi).subs(zero),
                     J_pose_j=e.jacobian(dpj).subs(zero), J_speed_bias_j=e.jacobian(dsj).subs(zero))
    return Values(**x), outputs


def imu_preintegration_step():
    """Our ImuPreintegrationStep: the mid-point step and F = ∂δx'/∂δx, V = ∂δx'/∂n at 0, the
    error state at t+1 read as [α'(δ), 2·vec(γ'⁻¹ ⊗ γ'(δ)), β'(δ), δb_a + n_ba·δt, δb_g + n_bg·δt]
    (derive/errors/imu.py's conventions: γ_true = γ ⊗ Exp(δθ), readings = true + noise)."""
    V3 = sf.V3.symbolic
    x = dict(alpha=V3("alpha"), beta=V3("beta"), gamma=sf.V4.symbolic("gamma"), acc_0=V3("acc_0"),
             gyr_0=V3("gyr_0"), acc_1=V3("acc_1"), gyr_1=V3("gyr_1"), ba=V3("ba"), bg=V3("bg"), dt=sf.Symbol("dt"))
    dx, n = _vec(15, "dx"), _vec(18, "nz")
    blk = lambda v, k: sf.V3(v[k], v[k + 1], v[k + 2])                 # noqa: E731
    dt = x["dt"]
    ba, bg = x["ba"] + blk(dx, 9), x["bg"] + blk(dx, 12)
    u0 = x["acc_0"] - blk(n, 0) - ba
    u1 = x["acc_1"] - blk(n, 6) - ba
    w_mid = (x["gyr_0"] - blk(n, 3) + x["gyr_1"] - blk(n, 9)) / 2 - bg
    g0 = _first_order_local(_quat(x["gamma"]), blk(dx, 3))
    g1 = g0 * sf.Rot3.from_tangent(w_mid * dt, sf.epsilon()).q
    a_mid = (_rotation(g0) * u0 + _rotation(g1) * u1) / 2
    beta = x["beta"] + blk(dx, 6)
    alpha_next = x["alpha"] + blk(dx, 0) + beta * dt + a_mid * (dt * dt / 2)
    beta_next = beta + a_mid * dt
    zero = {d: 0 for v in (dx, n) for d in v}
    g1_nominal = sf.Quaternion(xyz=sf.V3(g1.x, g1.y, g1.z).subs(zero), w=g1.w.subs(zero))
    d_theta = g1_nominal.conj() * g1
    state = sf.Matrix.block_matrix([[alpha_next], [2 * sf.V3(d_theta.x, d_theta.y, d_theta.z)], [beta_next],
                                    [blk(dx, 9) + blk(n, 12) * dt], [blk(dx, 12) + blk(n, 15) * dt]])
    outputs = Values(alpha_next=alpha_next.subs(zero), beta_next=beta_next.subs(zero),
                     gamma_next=sf.V4(g1_nominal.w, g1_nominal.x, g1_nominal.y, g1_nominal.z),
                     F=state.jacobian(dx).subs(zero), V=state.jacobian(n).subs(zero))
    return Values(**x), outputs


def imu_native_counts() -> dict:
    """SymForce 0.12's own IMU code (symforce/slam/imu_preintegration/manifold_symbolic.py),
    counted by our counter. Not the same outputs as ours (the bench's README says how)."""
    from symforce.jacobian_helpers import tangent_jacobians
    from symforce.slam.imu_preintegration import manifold_symbolic as ms

    V3, M33 = sf.V3.symbolic, sf.M33.symbolic
    args = dict(pose_i=sf.Pose3.symbolic("pose_i"), vel_i=V3("vel_i"), pose_j=sf.Pose3.symbolic("pose_j"),
                vel_j=V3("vel_j"), accel_bias_i=V3("accel_bias_i"), gyro_bias_i=V3("gyro_bias_i"),
                DR=sf.Rot3.symbolic("DR"), Dv=V3("Dv"), Dp=V3("Dp"), sqrt_info=sf.M99.symbolic("sqrt_info"),
                DR_D_gyro_bias=M33("DR_D_gyro_bias"), Dv_D_accel_bias=M33("Dv_D_accel_bias"),
                Dv_D_gyro_bias=M33("Dv_D_gyro_bias"), Dp_D_accel_bias=M33("Dp_D_accel_bias"),
                Dp_D_gyro_bias=M33("Dp_D_gyro_bias"), accel_bias_hat=V3("accel_bias_hat"),
                gyro_bias_hat=V3("gyro_bias_hat"), gravity=V3("gravity"), dt=sf.Symbol("dt"), epsilon=sf.epsilon())
    res = ms.internal_imu_residual(**args)
    wrt = [args[k] for k in ("pose_i", "vel_i", "pose_j", "vel_j", "accel_bias_i", "gyro_bias_i")]
    jac = tangent_jacobians(res, wrt)
    factor = our_count(Values(res=res, **{f"J{k}": J for k, J in enumerate(jac)}))
    # The same residual unweighted (sqrt_info = I), to separate the weighting's cost.
    args_unweighted = dict(args, sqrt_info=sf.M99.eye())
    res_u = ms.internal_imu_residual(**args_unweighted)
    jac_u = tangent_jacobians(res_u, [args_unweighted[k] for k in ("pose_i", "vel_i", "pose_j", "vel_j",
                                                                   "accel_bias_i", "gyro_bias_i")])
    factor_u = our_count(Values(res=res_u, **{f"J{k}": J for k, J in enumerate(jac_u)}))
    upd = ms.imu_manifold_preintegration_update(
        DR=sf.Rot3.symbolic("DR"), Dv=V3("Dv"), Dp=V3("Dp"), covariance=sf.M99.symbolic("cov"),
        DR_D_gyro_bias=M33("a"), Dv_D_accel_bias=M33("b"), Dv_D_gyro_bias=M33("c"), Dp_D_accel_bias=M33("d"),
        Dp_D_gyro_bias=M33("e"), accel_bias=V3("ba"), gyro_bias=V3("bg"), accel_cov_diagonal=V3("qa"),
        gyro_cov_diagonal=V3("qg"), accel_measurement=V3("acc"), gyro_measurement=V3("gyr"), dt=sf.Symbol("dt"),
        epsilon=sf.epsilon(), use_handwritten_derivatives=True)
    # new_DR is a Rot3: its storage (the quaternion SymForce's generated code writes).
    update = our_count(Values(**{f"o{k}": sf.M(v.to_storage()) if isinstance(v, sf.Rot3) else v
                                 for k, v in enumerate(upd)}))
    return {"factor": factor, "factor_unweighted": factor_u, "update": update}


COMPARED = {
    "ReprojectionErrorSe3Left": (reprojection_se3_left, "e, J_pose (2×6, T ← Exp(δξ)·T), J_point"),
    "HostToTargetWarp": (host_to_target_warp, "p2, J_pose, J_rho, J_intrinsics"),
    "PhotometricError": (photometric_error, "e, J_pose (photometric pose Jacobian), J_rho, J_intrinsics"),
    "RelativePoseErrorSe3Left": (lambda: _relative_pose(first_order_left),
                                 "between factor: e = Log(z⁻¹x_i⁻¹x_j) (SE(3) Log), J_i, J_j, left"),
    "RelativePoseErrorSe3Right": (lambda: _relative_pose(first_order_right),
                                  "between factor: e = Log(z⁻¹x_i⁻¹x_j), J_i, J_j, right"),
    "ImuError": (imu_error, "our eq 174 residual (15: α, 2·vec θ, β, b_a, b_g; unweighted) + J_pose_i, "
                            "J_speed_bias_i, J_pose_j, J_speed_bias_j (local q ⊗ Exp(δθ))"),
    "ImuPreintegrationStep": (imu_preintegration_step, "our mid-point step α', β', γ' + F (15×15), V (15×18)"),
    "ProjectEquidistant": (project_equidistant, "pixel, J_point, J_intrinsics, J_distortion (SphericalCameraCal, "
                                                "p0 = p1 = 0, critical_theta = π/2)"),
    "ProjectDoubleSphere": (project_double_sphere, "pixel, validity (SymForce: is_valid), J_point, J_intrinsics, "
                                                   "J_distortion (DoubleSphereCameraCal)"),
}


# SymForce's own IMU functions, counted beside the like-for-like rows (different outputs:
# bench/README.md, "The IMU rows").
NATIVE_NOTE = {
    "ImuError": ". SymForce's own factor (internal_imu_residual: 9-dim [Log θ, v, p], no bias rows, "
                "× lower-triangular sqrt_info) with its tangent Jacobians (9×24): {factor} ops, "
                "{factor_unweighted} with sqrt_info = I",
    "ImuPreintegrationStep": ". SymForce's own update (imu_manifold_preintegration_update, hand-written "
                             "derivatives: Euler step, 9×9 covariance and 5 bias Jacobians out, no F, V): "
                             "{update} ops",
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
    native = None
    for name, (build, what) in COMPARED.items():
        if args.kernels and name not in args.kernels:
            continue
        inputs, outputs = build()
        inputs["epsilon"] = sf.epsilon()   # SymForce's way of keeping Log finite at θ = 0
        entry = {"what": what, "ops": our_count(outputs)}
        if name in NATIVE_NOTE:
            native = native or imu_native_counts()
            entry["symforce_native"] = native
            entry["what"] += NATIVE_NOTE[name].format(**native)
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
            for i, (a, b) in enumerate(zip(mine, theirs)):
                if i in UNCHECKED.get(name, ()):
                    continue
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
