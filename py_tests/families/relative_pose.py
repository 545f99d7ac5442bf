"""Relative pose family (notes §5): valid inputs, an independent residual, its scale.

Inputs are built from the error they should produce: poses x_i, x_j at random, a
target error e whose rotation angle is stratified (0, 1e-9, 1e-5, tiny, around the
series switches θ ≈ 0.45 and θ = 1, medium, up to π − 1e-3), and z_ij = x_i⁻¹·x_j·Exp(e)⁻¹
(for g2o's form, z_ij = x_j·Exp(e)·x_i⁻¹), so E = Exp(e) up to rounding. The generic
finite-difference test steps by 1e-5, so angles stop at π − 1e-3 (a step must not cross
π, where Log jumps); the near-π points π − 1e-6 are tested with their own step in
py_tests/test_se3.py and cpp_tests/test_relative_pose.cpp.

Approximate kernels (J_r⁻¹ ≈ …) equal the exact Jacobians only at e = 0, so for them
e = 0: there the generic FD check applies exactly; how their error grows with |e| is
py_tests/test_se3.py's job.
"""

import numpy as np

from .. import numeric as N

ANGLES = [0.0, 1e-9, 1e-5, 1e-3, 0.3, 0.447, 0.448, 0.9, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 2.0, 3.0,
          np.pi - 1e-3]


def _errors(rng, n):
    k = len(ANGLES)
    angles = np.concatenate([ANGLES * (n // k + 1)])[:n].astype(float)
    rest = rng.uniform(0.0, np.pi - 1e-3, size=n)
    angles = np.where(np.arange(n) % 2 == 0, angles, rest)
    w = N.random_unit_vectors(rng, n) * angles[:, None]
    v = rng.uniform(-2.0, 2.0, size=(n, 3))
    return np.concatenate([w, v], axis=1)


def _pose(rng, n):
    w = N.rotation_vectors(rng, n, 3.1)
    return np.stack([N.so3_exp(x) for x in w]), rng.uniform(-3.0, 3.0, size=(n, 3))


def sample(meta, n, rng):
    e = _errors(rng, n)
    if "Approximate" in meta["name"]:
        e[:] = 0.0
    Ri, ti = _pose(rng, n)
    Rj, tj = _pose(rng, n)
    Rz, tz = np.empty_like(Ri), np.empty_like(ti)
    R, t = np.empty_like(Ri), np.empty_like(ti)
    for s in range(n):
        Ee = N.se3_exp(e[s])
        R[s], t[s] = Ee
        xi, xj = (Ri[s], ti[s]), (Rj[s], tj[s])
        if meta["name"] == "RelativePoseErrorG2o":      # E = x_j⁻¹·z·x_i
            Rz[s], tz[s] = N.se3_compose(N.se3_compose(xj, Ee), N.se3_inverse(xi))
        else:                                          # E = z⁻¹·x_i⁻¹·x_j
            Rz[s], tz[s] = N.se3_compose(N.se3_compose(N.se3_inverse(xi), xj), N.se3_inverse(Ee))
    values = {"R_i": Ri, "t_i": ti, "R_j": Rj, "t_j": tj, "R_ij": Rz, "t_ij": tz, "R": R, "t": t,
              "xi": e}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def _element(meta, inputs, s):
    if meta["name"] == "Se3Log":
        return inputs["R"][s], inputs["t"][s]
    xi, xj = (inputs["R_i"][s], inputs["t_i"][s]), (inputs["R_j"][s], inputs["t_j"][s])
    z = (inputs["R_ij"][s], inputs["t_ij"][s])
    if meta["name"] == "RelativePoseErrorG2o":
        return N.se3_compose(N.se3_compose(N.se3_inverse(xj), z), xi)
    return N.se3_compose(N.se3_inverse(z), N.se3_compose(N.se3_inverse(xi), xj))


def reference(meta, inputs):
    """e = Log(E) from numeric.py only (quaternion route + a linear solve for v); for
    Se3Exp R = expm(ξ^)'s rotation block, for Se3ExpJacobians J_r by its power series."""
    n = len(next(iter(inputs.values())))
    if meta["name"] == "Se3Exp":
        return np.stack([N.se3_exp(x)[0] for x in inputs["xi"]])
    if meta["name"] == "Se3ExpJacobians":
        return np.stack([N.se3_jacobian_by_series(x, "right") for x in inputs["xi"]])
    return np.stack([N.se3_log_via_quaternion(*_element(meta, inputs, s)) for s in range(n)])


def scale(meta, inputs):
    """S per sample: the size of the terms e is computed from — the translations that
    go into E's (π, for the angle, and 1 for the rotation entries)."""
    t = sum(np.linalg.norm(inputs[k], axis=1) for k in ("t_i", "t_j", "t_ij", "t") if k in inputs)
    if "xi" in inputs:                      # Exp: R's entries are O(1), J_r's O(1 + |v|)
        t = t + np.linalg.norm(inputs["xi"][:, 3:], axis=1)
    return np.pi + t
