"""Quaternion family (notes §8.1): a point rotated by a unit quaternion, X' = q ⊗ X ⊗ q*.

Hamilton, q = [w, x, y, z]. The reference is R(q)·X with R(q) the textbook matrix
(written out below, independently of derive/ and of numeric.quat_rotate, which the
property tests use as a second route)."""

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N


def rotation_matrix(q):
    """R(q) for q (..., 4): the homogeneous textbook form, which equals the map
    X ↦ q ⊗ X ⊗ q* for every q (|q|²·R(q/|q|) when |q| ≠ 1)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
    ], -2)


def sample(meta, n, rng):
    """q: first exactly the identity, then Exp of angles 1e-12, 1e-8, 1e-6, …, 3 rad
    (numeric.rotation_vectors: 0, tiny, around 1, large), and up to π; every third of the
    rest a uniformly random unit quaternion (normalised 4-D Gaussian); a random half of
    the samples after the first 8 negated (w < 0, the same rotation). X: random
    directions, |X| log-uniform in [1e-2, 1e2] (never 0: every Jacobian entry the
    mutation test picks is then nonzero in every sample)."""
    w = N.rotation_vectors(rng, n, np.pi)
    q = np.stack([N.quat_exp(v) for v in w])
    rest = np.arange(8, n)
    uniform = rest[rng.random(rest.size) < 1 / 3]
    g = rng.normal(size=(uniform.size, 4))
    q[uniform] = g / np.linalg.norm(g, axis=1, keepdims=True)
    flip = rest[rng.random(rest.size) < 0.5]
    q[flip] *= -1.0
    X = N.random_unit_vectors(rng, n) * np.exp(rng.uniform(np.log(1e-2), np.log(1e2), n))[:, None]
    values = {"q": q, "X": X}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def reference(meta, inputs):
    """X' = R(q)·X."""
    return np.einsum("nij,nj->ni", rotation_matrix(inputs["q"]), inputs["X"])


def scale(meta, inputs):
    """S per sample: (Σ|q_i|)²·Σ|X_k|, the sum of |q_i·q_j·X_k| over the products X' is
    summed from. (|q|²·|X| measured up to 0.54 of the FD tolerance: the FD's own
    rounding of Exp(δθ) ⊗ q enters through ∂X'/∂q ≈ 2|q||X| per coefficient.)"""
    q, X = inputs["q"], inputs["X"]
    return np.abs(q).sum(axis=1) ** 2 * np.abs(X).sum(axis=1)


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    cases = []
    q_unit = N.quat_exp(1.3 * B.GENERIC_AXIS)
    X = np.array([0.7, -1.1, 2.3])
    for label, q in (("q scaled by 2", 2.0 * q_unit), ("q scaled by 0.5", 0.5 * q_unit),
                     ("q scaled by 1e-3", 1e-3 * q_unit), ("q = -q (same rotation)", -q_unit),
                     ("q = 0", np.zeros(4)), ("angle 0", np.array([1.0, 0, 0, 0])),
                     ("angle pi", np.concatenate([[0.0], B.GENERIC_AXIS]))):
        expected = N.quat_rotate(q, X)           # |q|²·R(q/|q|)·X: exact for any q

        def check(meta, inputs, outputs, f32=False, expected=expected):
            B.all_finite(meta, inputs, outputs)
            B.close(outputs[0], expected, 1e-13, f32)
        # (no FD at q = 0: every Jacobian is 0 there and so is the FD tolerance's scale)
        cases.append(B.Case(meta["name"], label, dict(base, q=q, X=X), check, fd=bool(np.any(q))))
    return cases


# --- the audit of the notes' §8.1 (py_tests/test_audit_families.py; py_tests/audit_pins.py) --
AUDIT_PINS = (
    ("quaternion.eq183", "dimension", "line 6 adds the scalar (v × X̃)ᵀv to 3-vectors; every other line gives q⊗X⊗q*"),
    ("quaternion.eq184", "correct", "differentiating eq 183: ∂/∂w = 2(wX + v × X), ∂/∂v = 2(vᵀX I + vXᵀ − Xvᵀ − w[X]×)"),
    ("quaternion.eq185", "convention", "∂X̃'/∂w = 2(wX̃ + v × X̃) ≠ 0 and ∂w/∂v = −v/w: dropping it is right only at q1 (eq 186's condition)"),
    ("quaternion.eq186", "correct", "at q1 = [1, 0, 0, 0] eq 184's ∂/∂v is −2[X]×"),
    ("quaternion.eq187", "convention", "−2[X]× only at q = q1: the box drops eq 186's condition"),
)

AUDIT_EXPLAINS = {"quaternion.eq187": ("at q = q1", "drops")}

AUDIT_MUTATIONS = (("183", (1, 0)), ("184", (0, 0)), ("184", (2, 3)))


def audit_eq183_every_printed_line_but_the_sixth_agrees(findings):
    f = findings["quaternion.eq183"]
    verdicts = [(l["index"], l["verdict"]) for l in f["lines"]]
    assert verdicts == [(i, "dimension" if i == 6 else "correct") for i in range(1, 9)]
    six = f["lines"][5]
    assert "scalar" in six["explanation"] and "dropped it holds (correct)" in six["explanation"]
    assert f["final_line_correct"] is True


def audit_eq186_names_the_factor_two_against_j_theta(findings):
    text = findings["quaternion.eq186"]["explanation"]
    assert text.count("would not hold under ∂X̃'/∂δθ") == 2 and "6 of 9 entries differ" in text


def audit_eq187_holds_only_at_the_identity(findings):
    f = findings["quaternion.eq187"]
    assert len(f["entries"]) == 9                    # at a general q every entry differs
    assert f["evidence"]["symbolic_zero"] is False


def audit_j_v_is_twice_j_theta_at_the_identity(notes):
    # The relation the notes rely on (δq = [1, δθ/2]), from the derivation itself.
    import sympy as sp
    from derive import lie
    at_q1 = notes._IDENTITY
    J_v = notes._output("J_v").xreplace(at_q1)
    for name in ("J_theta_left", "J_theta_right"):
        assert (J_v - 2 * notes._output(name).xreplace(at_q1)).expand() == sp.zeros(3, 3)
    assert (J_v + 2 * lie.hat(notes.X_t)).expand() == sp.zeros(3, 3)


def audit_a_sign_error_in_the_box_is_caught(notes, points, formula):
    # +2[X̃]× matches no reading (J_v at q1 is −2[X̃]×, J_theta −[X̃]×).
    import dataclasses
    from derive import audit, lie
    broken = dataclasses.replace(formula("187"), notes=lambda: 2 * lie.hat(notes.X_t))
    assert audit.audit_formula(broken, notes.CONTEXT, points)[0]["verdict"] == "typo"


def audit_a_missing_factor_two_is_caught(notes, points, formula):
    # −[X̃]× in eq 186 would be J_theta, not the stated ∂X̃'/∂v.
    import dataclasses
    from derive import audit, lie
    broken = dataclasses.replace(formula("186"), notes=lambda: -lie.hat(notes.X_t))
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "convention" and "rotation-vector perturbation" in finding["explanation"]


def audit_sample_quaternions_are_unit(notes, points):
    q = np.stack([points[s] for s in notes.q], axis=1)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
