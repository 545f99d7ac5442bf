"""Reprojection family (notes §3): valid inputs, an independent residual, its scale."""

import math

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N


def sample(meta, n, rng):
    """Poses from rotation vectors spanning 0, 1e-8, tiny, the series threshold θ = 1,
    medium and up to 3 rad; points in front of the camera (depth Z' ∈ [0.5, 20], inside
    a ±40° field of view); intrinsics of real cameras; observations a few pixels off."""
    w = N.rotation_vectors(rng, n, 3.0)
    R = np.stack([N.so3_exp(v) for v in w])
    t = rng.uniform(-3.0, 3.0, size=(n, 3))
    depth = np.exp(rng.uniform(np.log(0.5), np.log(20.0), size=n))
    Xc = np.stack([rng.uniform(-0.8, 0.8, n) * depth, rng.uniform(-0.8, 0.8, n) * depth, depth], axis=1)
    X = np.einsum("nji,nj->ni", R, Xc - t)          # Rᵀ(X' − t)
    intrinsics = np.stack([rng.uniform(300, 1200, n), rng.uniform(300, 1200, n),
                           rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    p = N.project(Xc, intrinsics) + rng.normal(scale=3.0, size=(n, 2))
    values = {"R": R, "w": w, "t": t, "X": X, "p": p, "intrinsics": intrinsics}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


def _rotation(inputs):
    return inputs["R"] if "R" in inputs else np.stack([N.so3_exp(v) for v in inputs["w"]])


def reference(meta, inputs):
    """e = p − π(R·X + t), R given or Exp(w), from numeric.py only."""
    Xc = np.einsum("nij,nj->ni", _rotation(inputs), inputs["X"]) + inputs["t"]
    return inputs["p"] - N.project(Xc, inputs["intrinsics"])


def scale(meta, inputs):
    """S per sample: pixels and f·|X|/Z', the size of the terms e is computed from."""
    k = inputs["intrinsics"]
    Xc = np.einsum("nij,nj->ni", _rotation(inputs), inputs["X"]) + inputs["t"]
    size = (np.linalg.norm(inputs["X"], axis=1) + np.linalg.norm(inputs["t"], axis=1)
            + np.linalg.norm(Xc, axis=1))
    return (np.abs(inputs["p"]).max(axis=1) + np.abs(k[:, 2:]).max(axis=1)
            + np.abs(k[:, :2]).max(axis=1) * size / np.abs(Xc[:, 2]))


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    cases = []
    rot = "R" if "R" in base else "w"
    identity = np.eye(3) if rot == "R" else np.zeros(3)
    t = np.array([0.4, -0.3, 1.5])
    for label, Xc, check in (("zero depth Z' = 0", [0.3, -0.2, 0.0], B.residual_not_finite),
                             ("negative depth Z' = -2", [0.3, -0.2, -2.0], None)):
        # R = I exactly and X = X' − t: the kernel's X' = R·X + t is X' to the last bit
        x = dict(base, **{rot: identity, "t": t, "X": np.array(Xc) - t})
        if check is None:
            p, k = x["p"], x["intrinsics"]
            expected = p - N.project(np.array(Xc), k)      # the projection of a point behind

            def check(meta, inputs, outputs, f32=False, expected=expected):
                B.all_finite(meta, inputs, outputs)
                B.close(outputs[0], expected, 1e-12, f32)
        cases.append(B.Case(meta["name"], label, x, check, fd=check is not B.residual_not_finite))
    if rot == "w":
        for label, angle in (("|w| = 0", 0.0), ("|w| = pi", math.pi), ("|w| = 2 pi (J_l singular)", 2 * math.pi)):
            x = dict(base, w=angle * B.GENERIC_AXIS)
            Xc = np.array([0.3, -0.2, 2.0])
            x["X"] = N.so3_exp(x["w"]).T @ (Xc - x["t"])
            cases.append(B.Case(meta["name"], label, x, B.all_finite, fd=True))
    return cases


# --- the audit of the notes' §3 (py_tests/test_audit_families.py; py_tests/audit_pins.py) ---
AUDIT_PINS = (
    ("reprojection.eq19", "correct", "ln p(e) of the normal density is −½eᵀΩe up to its constant"),
    ("reprojection.eq21", "correct", "E's term eᵀΩe is −2 ln p(e) up to a constant, so arg min E is the MLE"),
    ("reprojection.eq24", "correct", "e(x) + J(x + Δx − x) = e(x) + JΔx, e's first-order Taylor polynomial"),
    ("reprojection.eq26", "correct", "c + 2bΔx + ΔxᵀHΔx is (e + JΔx)ᵀΩ(e + JΔx) for symmetric Ω"),
    ("reprojection.eq33", "correct", "p − p̂ = p − π(T, X) = p − π_k(π_h(T·X)), the kernels' residual"),
    ("reprojection.eq35", "correct", "each arg min's objective is one term ‖e‖² = eᵀe = (p − p̂)ᵀ(p − p̂)"),
    ("reprojection.eq38", "correct", "e + J_cΔ𝒯 + J_pΔX is e(𝒳 ⊕ Δ𝒳) to first order (J = [J_c, J_p])"),
    ("reprojection.eq40", "inconsistent", "line 2's b is the column Jᵀe, but eq 26 defines b = eᵀΩJ, a row"),
    ("reprojection.eq42", "correct", "𝒯 ⊕ Δ𝒯* and X ⊕ ΔX* (eq 43's ⊕) are the kernels' retractions"),
    ("reprojection.eq43", "correct", "Exp(Δw*)R, t + Δt*, X + ΔX*: the SO3xR3-left and euclidean retractions"),
    ("reprojection.eq44", "correct", "p is constant, so ∂(p − π)/∂𝒯 = ∂(−π)/∂𝒯 = J_c"),
    ("reprojection.eq45", "convention", "the chain of ∂p̂ factors is ∂p̂/∂𝒯 = −∂e/∂𝒯 (the '+ sign'); shapes right"),
    ("reprojection.eq46", "correct", "∂(K̃p̃)/∂p̃ = K̃ = [[f, 0, c_x], [0, f, c_y]]"),
    ("reprojection.eq47", "correct", "∂(X'/Z')/∂Z' = −X'/Z'², the constant 1 and W give zero row/column"),
    ("reprojection.eq48", "correct", "∂(R·X + t)/∂t = I, the homogeneous 1 gives a zero row"),
    ("reprojection.eq50", "inconsistent", "R·(X + t) = R·X + R·t, not eq 33's R·X + t"),
    ("reprojection.eq52", "correct", "[1] Exp(w + Δw) and [2] Exp(Δw)·Exp(w) are the two retractions"),
    ("reprojection.eq53", "correct", "both BCH lines hold to first order in Δw (J_l·J_l⁻¹ = I)"),
    ("reprojection.eq54", "typo", "line 2's '(exp([w]×)X_t − exp([w]×)X_t)' in one parenthesis is 0; −[R·X_t]×·J_l is right"),
    ("reprojection.eq57", "correct", "−[R·X_t]× under R ← Exp(Δw)R, with eq 50's X' = R·X_t"),
    ("reprojection.eq59", "convention", "−[X']× is the SE(3)-left block; eq 43's update gives −[R·X]×"),
    ("reprojection.eq60", "typo", "[0,1] f(1+X'²)/Z'² and [1,0] −f(1+y'²)/Z'² should have Z'² for the 1"),
    ("reprojection.eq61", "correct", "p is constant, so ∂(p − π)/∂X = ∂(−π)/∂X = J_p"),
    ("reprojection.eq62", "dimension", "∂X'/∂X = [R; 0] is 4×3, so J_p is 2×3, not 2×4"),
    ("reprojection.eq63", "correct", "∂[R·X + t; 1]/∂X = [R; 0]"),
    ("reprojection.eq64", "dimension", "the product with [R; 0] is 2×3, stated ∈ R^{2×4}"),
    ("reprojection.eq65", "convention", "it is ∂p̂/∂X = −∂e/∂X, the '+ sign' announced after eq 45"),
)

AUDIT_ENTRIES = {
    "reprojection.eq60": [[0, 1], [1, 0]],          # exactly the two misprinted entries
    # under eq 43's update the rotation block is −[R·X]×: its six off-diagonal entries
    "reprojection.eq59": [[0, 1], [0, 2], [1, 0], [1, 2], [2, 0], [2, 1]],
    "reprojection.eq50": [[0, 0], [1, 0], [2, 0]],  # all three rows
}

AUDIT_EXPLAINS = {
    "reprojection.eq60": ("SE(3)", "sign", "3×6"),  # line 1's ∂p̃/∂p̃ makes it 3×6
    "reprojection.eq65": ("opposite sign",),
    "reprojection.eq50": ("eq 33",),
    "reprojection.eq54": ("identically zero",),     # the misplaced parenthesis
    "reprojection.eq62": ("∂X'/∂X is stated R^{4×4} but is 4×3",),
}

AUDIT_MUTATIONS = (("47", (0, 2)), ("63", (1, 2)), ("65", (0, 0)))

AUDIT_UNREAD = (("60", "y'"),)      # without reading y' as Y'


def audit_eq60_entries_are_transcribed_as_printed(findings):
    f = findings["reprojection.eq60"]
    assert "y'" in f["entries"][1]["notes"]
    assert "Z'**2" in f["entries"][0]["derived"]


def audit_eq65_is_a_pure_sign_flip(findings):
    assert len(findings["reprojection.eq65"]["entries"]) == 6


def audit_eq62_its_shapes_line_is_the_wrong_one(findings):
    # line 1 prints the chain, line 2 its shapes: R^{4×4} for ∂X'/∂X = [R; 0] (4×3)
    f = findings["reprojection.eq62"]
    assert [(l["index"], l["verdict"]) for l in f["lines"]] == [(1, "dimension"), (2, "dimension")]
    assert "∂X'/∂X is stated R^{4×4} but is 4×3" in f["lines"][1]["explanation"]


def audit_eq46_and_eq48_every_printed_line_has_an_entry(findings):
    # eq 46 prints three lines (∂/∂p̃ K̃p̃, K̃, the matrix), eq 48 four
    for fid, count in (("reprojection.eq46", 3), ("reprojection.eq48", 4)):
        lines = findings[fid]["lines"]
        assert [l["index"] for l in lines] == list(range(1, count + 1)), fid
        assert all(l["verdict"] == "correct" for l in lines) and lines[-1]["final"], fid
