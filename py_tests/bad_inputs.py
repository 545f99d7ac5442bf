"""Boundary and bad inputs for every generated kernel, with the behaviour each kernel's doc
comment promises for them (its "Preconditions" and "Non-finite inputs" paragraphs).

A case is one input sample (no batch dimension) and a check of the outputs. Generic cases
come from generated/kernels.json alone, so every kernel of every family gets them:

* NaN in each input entry, one at a time: every output entry that depends on that entry
  (it changes when the entry is nudged, at the same point) must be NaN;
* +Inf and −Inf in each input entry: no exception and outputs of the documented shapes
  (what they hold is unspecified; the C++ run must agree with NumPy entry by entry);
* each rotation input set to the identity (angle 0) and to exact rotations by π about
  x, y and z, and to π − 1e-6 about a generic axis: every output finite (a Log at a
  relative angle of exactly π included); and pushed off orthonormal by noise of 1e-6 and
  1e-2 per entry: every output finite.

Family cases (FAMILY_CASES) add what each family's preconditions name: zero and negative
depth, points at infinity, degenerate lines, non-unit quaternions, an exact π in a Log.
A family with no entry there fails test_every_family_has_boundary_cases, naming itself.

Expected values are derived here or in numeric.py / py_tests/families, never from the
kernels' own formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import numeric as N

PI_ROTATIONS = {"pi_x": np.diag([1.0, -1.0, -1.0]), "pi_y": np.diag([-1.0, 1.0, -1.0]),
                "pi_z": np.diag([-1.0, -1.0, 1.0])}
GENERIC_AXIS = np.array([0.48, -0.6, 0.64])      # unit: 0.2304 + 0.36 + 0.4096 = 1


@dataclass
class Case:
    kernel: str
    name: str
    inputs: dict                     # {input name: array}, one sample
    check: Callable                  # check(meta, inputs, outputs, f32=False) raises AssertionError
    fd: bool = False                 # also compare the Jacobians with finite differences
    kind: str = "family"             # "nan", "inf", "rotation" or "family" (for the counts)
    depends: dict = field(default_factory=dict)


# --- checks ---------------------------------------------------------------------------------
def all_finite(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        assert np.all(np.isfinite(out)), f"{spec['name']} is not finite: {out}"


def residual_not_finite(meta, inputs, outputs, f32=False):
    assert not np.all(np.isfinite(outputs[0])), f"residual is finite: {outputs[0]}"


def jacobians_not_finite(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        if spec["role"] == "jacobian":
            assert not np.all(np.isfinite(out)), f"{spec['name']} is finite: {out}"


def shapes_only(meta, inputs, outputs, f32=False):
    for spec, out in zip(ordered_outputs(meta), outputs):
        assert out.shape == tuple(spec["shape"]), (spec["name"], out.shape)


def close(got, expected, rel64, f32):
    """|got − expected| ≤ rel·max(1, max|expected|): rel64 in double; in float, 64 float32
    ulps (the expected value is computed in double, so float rounding is all that's left)."""
    rel = 64 * float(np.finfo(np.float32).eps) if f32 else rel64
    expected = np.asarray(expected, dtype=float)
    tol = rel * max(1.0, float(np.abs(expected).max()))
    err = float(np.abs(np.asarray(got, dtype=float) - expected).max())
    assert err <= tol, f"off by {err:.3g} (tolerance {tol:.3g}): {got} vs {expected}"


def ordered_outputs(meta):
    """The main output first, then the others in kernels.json order (the Python return order)."""
    main = [o for o in meta["outputs"] if o["main"]]
    return main + [o for o in meta["outputs"] if not o["main"]]


def both(*checks):
    def check(meta, inputs, outputs, f32=False):
        for c in checks:
            c(meta, inputs, outputs, f32)
    return check


# --- generic cases ---------------------------------------------------------------------------
def _entries(inputs, meta):
    for spec in meta["inputs"]:
        value = np.asarray(inputs[spec["name"]], dtype=float)
        for index in np.ndindex(value.shape):
            yield spec["name"], index


def _with(inputs, name, index, value):
    out = {k: np.array(v, dtype=float, copy=True) for k, v in inputs.items()}
    if index == ():
        out[name] = np.array(value, dtype=float)
    else:
        out[name][index] = value
    return out


def nan_check(depends):
    """Entries that depend on the NaN'd input entry must be NaN (the rest: anything)."""
    def check(meta, inputs, outputs, f32=False):
        for spec, out, dep in zip(ordered_outputs(meta), outputs, depends):
            missed = dep & ~np.isnan(out)
            assert not missed.any(), (f"{spec['name']}: entries {np.argwhere(missed).tolist()} depend on "
                                      f"the NaN input but are {out[missed]}")
    return check


def dependence(evaluate, meta, inputs, name, index):
    """Which output entries change when input entry (name, index) is nudged by ±1e-3
    (relative), at this point: a boolean mask per output."""
    base = evaluate(meta, inputs)
    x = float(np.asarray(inputs[name])[index])
    h = 1e-3 * max(1.0, abs(x))
    masks = [np.zeros(b.shape, dtype=bool) for b in base]
    for sign in (1.0, -1.0):
        moved = evaluate(meta, _with(inputs, name, index, x + sign * h))
        for m, a, b in zip(masks, moved, base):
            m |= (a != b) & np.isfinite(a) & np.isfinite(b)
    return masks


def generic_cases(meta, inputs, evaluate):
    cases = []
    for name, index in _entries(inputs, meta):
        where = f"{name}{list(index) if index else ''}"
        dep = dependence(evaluate, meta, inputs, name, index)
        cases.append(Case(meta["name"], f"nan in {where}", _with(inputs, name, index, np.nan),
                          nan_check(dep), kind="nan", depends={"masks": dep}))
        for sign in (1.0, -1.0):
            cases.append(Case(meta["name"], f"{'+' if sign > 0 else '-'}inf in {where}",
                              _with(inputs, name, index, sign * np.inf), shapes_only, kind="inf"))
    rotations = [i["name"] for i in meta["inputs"] if i["kind"] == "rotation"]
    specials = {"angle 0": np.eye(3), **{f"angle pi ({k[-1]})": v for k, v in PI_ROTATIONS.items()},
                "angle pi-1e-6": N.so3_exp((math.pi - 1e-6) * GENERIC_AXIS)}
    drift = np.random.default_rng(7).normal(size=(2, 3, 3))
    for rot in rotations:
        # documented: a rotation slightly off orthonormal still gives finite values
        for scale_, noise in zip((1e-6, 1e-2), drift):
            x = dict(inputs, **{rot: np.asarray(inputs[rot]) + scale_ * noise})
            cases.append(Case(meta["name"], f"{rot} off orthonormal by {scale_:g}", x, all_finite,
                              kind="rotation"))
        for label, R in specials.items():
            x = dict(inputs, **{rot: R.copy()})
            # (no FD check here: a rotation swapped in breaks the geometry the family's
            # FD scale model assumes; the family cases below place their points for it)
            cases.append(Case(meta["name"], f"{rot} at {label}", x, all_finite, kind="rotation"))
    return cases


# --- family cases ----------------------------------------------------------------------------
def _reprojection(meta, base):
    cases = []
    rot = "R" if "R" in base else "w"
    identity = np.eye(3) if rot == "R" else np.zeros(3)
    t = np.array([0.4, -0.3, 1.5])
    for label, Xc, check in (("zero depth Z' = 0", [0.3, -0.2, 0.0], residual_not_finite),
                             ("negative depth Z' = -2", [0.3, -0.2, -2.0], None)):
        # R = I exactly and X = X' − t: the kernel's X' = R·X + t is X' to the last bit
        x = dict(base, **{rot: identity, "t": t, "X": np.array(Xc) - t})
        if check is None:
            p, k = x["p"], x["intrinsics"]
            expected = p - N.project(np.array(Xc), k)      # the projection of a point behind

            def check(meta, inputs, outputs, f32=False, expected=expected):
                all_finite(meta, inputs, outputs)
                close(outputs[0], expected, 1e-12, f32)
        cases.append(Case(meta["name"], label, x, check, fd=check is not residual_not_finite))
    if rot == "w":
        for label, angle in (("|w| = 0", 0.0), ("|w| = pi", math.pi), ("|w| = 2 pi (J_l singular)", 2 * math.pi)):
            x = dict(base, w=angle * GENERIC_AXIS)
            Xc = np.array([0.3, -0.2, 2.0])
            x["X"] = N.so3_exp(x["w"]).T @ (Xc - x["t"])
            cases.append(Case(meta["name"], label, x, all_finite, fd=True))
    return cases


def _photometric(meta, base):
    cases = []
    k = np.array([500.0, 480.0, 320.0, 240.0])
    p1 = np.array([k[2], k[3]])          # the principal point: K⁻¹[p1; 1] = (0, 0, 1) exactly
    for label, rho, tz, check in (("point at infinity rho = 0", 0.0, 0.5, all_finite),
                                  ("zero target depth", 0.5, -2.0,
                                   # e = I1 − I2 (I2 sampled by the caller) holds no warp
                                   jacobians_not_finite if "I2" in base else residual_not_finite),
                                  ("negative target depth", 0.5, -4.0, all_finite)):
        # R = I: the target depth is 1 + ρ·t_z, exactly 0 for ρ = 0.5, t_z = −2
        x = dict(base, R=np.eye(3), t=np.array([0.1, -0.05, tz]), p1=p1, rho=np.array(rho), intrinsics=k)
        if "corner" in x:
            x["corner"] = np.array([300.0, 200.0])
        cases.append(Case(meta["name"], label, x, check, fd=check is all_finite))
    return cases


def _log_at_pi(meta, inputs, outputs, f32=False):
    """At a relative rotation of exactly π about x (diag(1, −1, −1); the other rotations the
    identity): finite, and the documented Log ω = (π, 0, 0) (its largest component
    positive), v = J_l(ω)⁻¹·t_E for the translation t_E of the pose E whose Log the kernel
    takes (numeric.py's SE(3) products and J_l)."""
    all_finite(meta, inputs, outputs)
    x = {k: (np.asarray(v, np.float32).astype(float) if f32 else np.asarray(v, dtype=float))
         for k, v in inputs.items()}
    if meta["name"] == "Se3Log":
        E = (x["R"], x["t"])
    else:
        xi, xj, z = (x["R_i"], x["t_i"]), (x["R_j"], x["t_j"]), (x["R_ij"], x["t_ij"])
        if meta["name"] == "RelativePoseErrorG2o":       # Log(x_j⁻¹·z·x_i)
            E = N.se3_compose(N.se3_inverse(xj), N.se3_compose(z, xi))
        else:                                           # Log(z⁻¹·x_i⁻¹·x_j)
            E = N.se3_compose(N.se3_inverse(z), N.se3_compose(N.se3_inverse(xi), xj))
    assert np.trace(E[0]) == -1.0 and E[0][0, 0] == 1.0        # exactly π about x
    w = np.array([math.pi, 0.0, 0.0])
    close(outputs[0], np.concatenate([w, np.linalg.solve(N.so3_left_jacobian(w), E[1])]), 1e-13, f32)


def _se3_exp(meta, base):
    # Exp has no singularity: finite and accurate at |ω| = 0, 1e-9, exactly π, 2π and 10
    # (references: numeric.py's matrix exponential and the power series of J_r, J_l).
    cases = []
    for label, angle in (("xi = 0", 0.0), ("angle 1e-9", 1e-9), ("angle exactly pi", math.pi),
                         ("angle 2 pi", 2 * math.pi), ("angle 10", 10.0)):
        xi = np.concatenate([angle * GENERIC_AXIS, [0.3, -1.2, 0.8]])
        # the series reference sums terms up to |ad_ξ|^k/k! ≈ 3e3 at |ω| = 10: ~1e-12 there
        rel = 1e-13 if angle < 4 else 1e-11

        def check(meta, inputs, outputs, f32=False, rel=rel):
            all_finite(meta, inputs, outputs)
            x = np.asarray(inputs["xi"], np.float32).astype(float) if f32 else inputs["xi"]
            if meta["name"] == "Se3Exp":
                refs = N.se3_exp(x)
            else:
                refs = (N.se3_jacobian_by_series(x, "right"), N.se3_jacobian_by_series(x, "left"))
            for got, ref in zip(outputs, refs):
                close(got, ref, rel, f32)
        cases.append(Case(meta["name"], label, dict(base, xi=xi), check))
    return cases


def _relative_pose(meta, base):
    if meta["name"].startswith("Se3Exp"):
        return _se3_exp(meta, base)
    cases = []
    rots = [i["name"] for i in meta["inputs"] if i["kind"] == "rotation"]
    target = "R" if meta["name"] == "Se3Log" else "R_ij"
    # FD: not across the branch cut at π (a step of 1e-5 from π − 1e-6 crosses it), and
    # not for the kernels whose Jacobians are documented approximations
    exact = "Approximate" not in meta["name"]
    for label, R, check, fd in (
            ("relative angle exactly pi", PI_ROTATIONS["pi_x"], _log_at_pi, False),
            ("relative angle pi - 1e-6", N.so3_exp((math.pi - 1e-6) * GENERIC_AXIS), "accurate", False),
            ("relative angle pi - 1e-2", N.so3_exp((math.pi - 1e-2) * GENERIC_AXIS), "accurate", exact),
            ("relative angle 0", np.eye(3), "accurate", exact)):
        x = dict(base, **{r: np.eye(3) for r in rots})
        x[target] = R.copy()
        if check == "accurate":
            def check(meta, inputs, outputs, f32=False):
                from .families import relative_pose as fam
                all_finite(meta, inputs, outputs)
                if f32:      # the reference at the inputs the float kernel really saw
                    inputs = {k: np.asarray(v, np.float32).astype(float) for k, v in inputs.items()}
                ref = fam.reference(meta, {k: np.asarray(v)[None] for k, v in inputs.items()})[0]
                # documented: accurate to rounding up to π − 1e-6, in double and float
                close(outputs[0], ref, 1e-10, f32)
        cases.append(Case(meta["name"], label, x, check, fd=fd))
    return cases


def _line(meta, base):
    name = meta["name"]
    cases = []
    if name.startswith("LineReprojection"):
        # through the camera centre: m = 0 (w = (0, 1)), camera at the world origin
        x = dict(base, U=np.eye(3), w=np.array([0.0, 1.0]), R=np.eye(3), t=np.zeros(3))
        cases.append(Case(name, "line through the camera centre", x, residual_not_finite))
        # in the principal plane Z = 0, missing the centre: m = (0, 0, −1), d = (1, 0, 0)
        U = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])   # [m̂, d̂, m̂ × d̂]
        x = dict(base, U=U, w=np.array([1.0, 1.0]) / math.sqrt(2.0), R=np.eye(3), t=np.zeros(3))
        cases.append(Case(name, "line in the principal plane", x, residual_not_finite))
    elif name == "PluckerToOrthonormal":
        def u_nan_w_finite(meta, inputs, outputs, f32=False):
            U, w = outputs
            assert np.isnan(U).any(), U
            assert np.all(np.isfinite(w)), w
        for label, L in (("m = 0 (line through the origin)", [0, 0, 0, 0.3, -0.4, 1.2]),
                         ("d = 0", [0.3, -0.4, 1.2, 0, 0, 0])):
            cases.append(Case(name, label, dict(base, L=np.array(L, dtype=float)), u_nan_w_finite))

        def w_not_finite(meta, inputs, outputs, f32=False):
            assert not np.all(np.isfinite(outputs[1])), outputs[1]
        cases.append(Case(name, "L = 0", dict(base, L=np.zeros(6)), w_not_finite))
    elif name == "OrthonormalToPlucker":
        U = np.array([[2.0, 0.5, -1.0], [0.3, 3.0, 0.2], [-0.7, 0.1, 1.5]])     # not a rotation
        cases.append(Case(name, "U not a rotation, w not unit", dict(base, U=U, w=np.array([3.0, -4.0])),
                          all_finite))
    elif name.startswith("PluckerTransform"):
        R = np.array([[2.0, 0.5, -1.0], [0.3, 3.0, 0.2], [-0.7, 0.1, 1.5]])
        L = np.array([1.0, 2.0, 3.0, 0.5, 0.5, 0.5])                           # m not ⊥ d
        cases.append(Case(name, "R not a rotation, L off the Klein quadric", dict(base, R=R, L=L), all_finite))
    return cases


def _quaternion(meta, base):
    cases = []
    q_unit = N.quat_exp(1.3 * GENERIC_AXIS)
    X = np.array([0.7, -1.1, 2.3])
    for label, q in (("q scaled by 2", 2.0 * q_unit), ("q scaled by 0.5", 0.5 * q_unit),
                     ("q scaled by 1e-3", 1e-3 * q_unit), ("q = -q (same rotation)", -q_unit),
                     ("q = 0", np.zeros(4)), ("angle 0", np.array([1.0, 0, 0, 0])),
                     ("angle pi", np.concatenate([[0.0], GENERIC_AXIS]))):
        expected = N.quat_rotate(q, X)           # |q|²·R(q/|q|)·X: exact for any q

        def check(meta, inputs, outputs, f32=False, expected=expected):
            all_finite(meta, inputs, outputs)
            close(outputs[0], expected, 1e-13, f32)
        # (no FD at q = 0: every Jacobian is 0 there and so is the FD tolerance's scale)
        cases.append(Case(meta["name"], label, dict(base, q=q, X=X), check, fd=bool(np.any(q))))
    return cases


def _imu(meta, base):
    # Documented: every input gives a finite result; nothing is normalised.
    name, cases = meta["name"], []
    identity_q = np.array([1.0, 0.0, 0.0, 0.0])
    if name == "ImuPreintegrationStep":
        def nothing_moves(meta, inputs, outputs, f32=False):
            # δt = 0: the state is unchanged, F = I and V = 0 (every noise enters with δt)
            all_finite(meta, inputs, outputs)
            a, b, g, F, V = outputs
            for got, want in ((a, inputs["alpha"]), (b, inputs["beta"]), (g, inputs["gamma"]),
                              (F, np.eye(15)), (V, np.zeros((15, 18)))):
                close(got, want, 1e-15, f32)

        def no_turn(meta, inputs, outputs, f32=False):
            all_finite(meta, inputs, outputs)       # ω̄ = 0: Exp's series branch at exactly 0
            close(outputs[2], inputs["gamma"], 1e-15, f32)
        cases += [Case(name, "dt = 0", dict(base, dt=np.array(0.0)), nothing_moves),
                  Case(name, "gyro readings equal to the bias (no rotation)",
                       dict(base, gyr_0=base["bg"].copy(), gyr_1=base["bg"].copy()), no_turn, fd=True),
                  Case(name, "gamma scaled by 2 (not unit)", dict(base, gamma=2.0 * base["gamma"]),
                       all_finite)]
    else:
        def at_rest(meta, inputs, outputs, f32=False):
            # Both states at the origin, at rest, biases at their linearisation point, the
            # preintegration the identity, no gravity: e = 0 exactly (r = W·0 likewise).
            all_finite(meta, inputs, outputs)
            close(outputs[0], np.zeros(15), 1e-15, f32)
        rest = dict(base, p_i=np.zeros(3), p_j=np.zeros(3), v_i=np.zeros(3), v_j=np.zeros(3),
                    q_i=identity_q, q_j=identity_q, gamma=identity_q, alpha=np.zeros(3), beta=np.zeros(3),
                    ba_i=base["ba_lin"].copy(), ba_j=base["ba_lin"].copy(),
                    bg_i=base["bg_lin"].copy(), bg_j=base["bg_lin"].copy(), gravity=np.zeros(3))
        cases += [Case(name, "both states at rest, identity preintegration", rest, at_rest, fd=True),
                  Case(name, "delta_t = 0", dict(base, delta_t=np.array(0.0)), all_finite),
                  Case(name, "q_j = -q_j (same rotation, other sign)", dict(base, q_j=-base["q_j"]), all_finite),
                  Case(name, "q_i scaled by 2 (not unit)", dict(base, q_i=2.0 * base["q_i"]), all_finite)]
    return cases


FAMILY_CASES = {"reprojection": _reprojection, "photometric": _photometric,
                "relative_pose": _relative_pose, "line": _line, "quaternion": _quaternion,
                "imu": _imu}
