"""Line family (notes §6): valid Plücker lines, an independent residual, its scale.

Written again by hand, independently of derive/ and of the kernels' formulas:

* (U, w) from L = [m; d] (`plucker_to_orthonormal`): U = [m̂, d̂, unit(m̂ × d̂)] from
  the normalised columns, w = (|m|, |d|)/hypot(|m|, |d|); back, L = [w1·u1; w2·u2].
* The reference residual does not use the Plücker transform or K_L = det(K)·K⁻ᵀ: it takes
  a point P of the line and its direction δ in the camera, P = R·p0 + t, δ = R·d (p0 the
  line's point closest to the world origin, d × m/|d|²), and the image line through
  their homogeneous images, l = (K·P) × (K·δ) (the line through K·P and K·(P + δ)), which
  equals K_L·m_c exactly (for m ⊥ d; with any depth signs), including its sign. Then
  e = [x̃_sᵀl, x̃_eᵀl]/hypot(l1, l2), x̃ = [u, v, 1].
* The reference Plücker transform is the same construction: L_c = [P × δ; δ].
"""

import math

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N

# --- independent conversions (batched over the first axis) -------------------------------


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def plucker_to_orthonormal(L):
    """(U, w) of Plücker lines L (..., 6): U = [m̂, d̂, unit(m̂ × d̂)], w = (|m|, |d|)/|L|."""
    L = np.asarray(L, dtype=float)
    m, d = L[..., :3], L[..., 3:]
    mh, dh = _unit(m), _unit(d)
    U = np.stack([mh, dh, _unit(np.cross(mh, dh))], axis=-1)
    nm, nd = np.linalg.norm(m, axis=-1), np.linalg.norm(d, axis=-1)
    return U, np.stack([nm, nd], axis=-1) / np.hypot(nm, nd)[..., None]


def orthonormal_to_plucker(U, w):
    """L = [w1·u1; w2·u2] (..., 6)."""
    U, w = np.asarray(U, dtype=float), np.asarray(w, dtype=float)
    return np.concatenate([w[..., :1] * U[..., :, 0], w[..., 1:] * U[..., :, 1]], axis=-1)


def camera_point_and_direction(L, R, t):
    """A point P and the direction δ of the line L (world) in the camera, X_c = R·X_w + t:
    P = R·p0 + t with p0 = d × m/|d|² (the point closest to the world origin), δ = R·d."""
    L = np.asarray(L, dtype=float)
    m, d = L[..., :3], L[..., 3:]
    p0 = np.cross(d, m) / np.sum(d * d, axis=-1, keepdims=True)
    return (np.einsum("...ij,...j->...i", R, p0) + t, np.einsum("...ij,...j->...i", R, d))


def camera_matrix(k):
    k = np.asarray(k, dtype=float)
    K = np.zeros(k.shape[:-1] + (3, 3))
    K[..., 0, 0], K[..., 1, 1], K[..., 0, 2], K[..., 1, 2] = k[..., 0], k[..., 1], k[..., 2], k[..., 3]
    K[..., 2, 2] = 1.0
    return K


def image_line(L, R, t, k):
    """l = (K·P) × (K·δ): the image of the line L (world) through the camera (R, t, k)."""
    P, delta = camera_point_and_direction(L, R, t)
    K = camera_matrix(k)
    return np.cross(np.einsum("...ij,...j->...i", K, P), np.einsum("...ij,...j->...i", K, delta))


def homogeneous(x):
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)


def line_residual(L, R, t, k, x_s, x_e):
    l = image_line(L, R, t, k)
    n = np.hypot(l[..., 0], l[..., 1])
    return np.stack([np.sum(homogeneous(x_s) * l, axis=-1),
                     np.sum(homogeneous(x_e) * l, axis=-1)], axis=-1) / n[..., None]


# --- the sampler ----------------------------------------------------------------------------
def _point_in_front(rng, tan_fov):
    z = np.exp(rng.uniform(np.log(1.5), np.log(10.0)))
    return np.array([rng.uniform(-tan_fov, tan_fov) * z, rng.uniform(-tan_fov, tan_fov) * z, z])


def _target(P_candidates, d_c, min_sin=0.3):
    """The first candidate camera point whose viewing ray makes an angle of at least
    asin(min_sin) with the line's direction d_c (so the line stays ≥ 0.3·|P| from the
    camera centre, and its image is well conditioned)."""
    for P in P_candidates:
        if np.linalg.norm(np.cross(_unit(P), _unit(d_c))) >= min_sin:
            return P
    raise AssertionError("no camera point away from the line's direction")


def _end_points(P, d_c, k, frac, offsets):
    """Observed end points: the images of P and of P + s·d_c (s = ±frac·Z, the sign that
    keeps the second point at depth ≥ Z/2), shifted by `offsets` pixels (2, 2)."""
    s = frac * P[2] / np.linalg.norm(d_c)
    if P[2] + s * d_c[2] < 0.5 * P[2]:
        s = -s
    ends = np.stack([N.project(P, k), N.project(P + s * d_c, k)]) + offsets
    return ends[0], ends[1]


def sample(meta, n, rng):
    """World lines (U₀, ρ): U₀ = Exp of rotation vectors spanning exactly 0, 1e-12, 1e-8, …,
    up to 3.1 rad (numeric.rotation_vectors, shuffled so its special angles meet other
    camera rotations), the line {−ρ·u₃ + s·u₂} at distance ρ ∈ [0.2, 10] (log-uniform) from
    the world origin, so m = ρ·u₁ ⊥ d = u₂. Camera rotations R likewise stratified (0, tiny,
    …, 3 rad). The line is put in front of the camera: a camera point P (depth 1.5–10, inside
    ±39° or, if the line runs too close to that ray, ±51°) whose ray is ≥ 17° from the line's
    camera direction, and t = P − R·p for a point p of the line. L = c·[m; d] with c = ±(0.1
    to 10) (a homogeneous line, either orientation; c > 0 for the first 24 samples), and
    (U, w) from L by the independent conversion above (so w > 0 and, for c < 0, U =
    [−u₁, −u₂, u₃]). Intrinsics with fx ≠ fy (fy/fx ∈ [0.6, 0.9] ∪ [1.1, 1.6]); observed
    end points: the images of two points of the line plus N(0, 2 px) noise each."""
    R = np.stack([N.so3_exp(v) for v in N.rotation_vectors(rng, n, 3.0)])
    wu = N.rotation_vectors(rng, n, 3.1)
    wu = np.concatenate([wu[:1], rng.permutation(wu[1:])])    # sample 0: R = U₀ = I
    U0 = np.stack([N.so3_exp(v) for v in wu])
    rho = np.exp(rng.uniform(np.log(0.2), np.log(10.0), size=n))
    c = np.exp(rng.uniform(np.log(0.1), np.log(10.0), size=n))
    c[24:] *= np.where(rng.random(n - 24) < 0.5, -1.0, 1.0)
    fx = rng.uniform(300, 1200, n)
    ratio = np.where(rng.random(n) < 0.5, rng.uniform(0.6, 0.9, n), rng.uniform(1.1, 1.6, n))
    k = np.stack([fx, fx * ratio, rng.uniform(200, 700, n), rng.uniform(150, 500, n)], axis=1)
    t = np.empty((n, 3))
    x_s, x_e = np.empty((n, 2)), np.empty((n, 2))
    for s in range(n):
        u2, u3 = U0[s][:, 1], U0[s][:, 2]
        d_c = R[s] @ u2
        P = _target([_point_in_front(rng, 0.8 if j >= 20 else 0.5) for j in range(200)], d_c)
        p = -rho[s] * u3 + rng.uniform(-1.0, 1.0) * u2
        t[s] = P - R[s] @ p
        x_s[s], x_e[s] = _end_points(P, d_c, k[s], rng.uniform(0.1, 0.5), rng.normal(scale=2.0, size=(2, 2)))
    L = c[:, None] * np.concatenate([rho[:, None] * U0[:, :, 0], U0[:, :, 1]], axis=1)
    U, w = plucker_to_orthonormal(L)
    values = {"U": U, "w": w, "R": R, "t": t, "intrinsics": k, "x_s": x_s, "x_e": x_e, "L": L}
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


# --- hooks of py_tests/test_kernels_fd.py ----------------------------------------------------
# The special rotations of test_special_points_are_finite_and_accurate, for U as well.
SPECIAL_ROTATIONS = np.array([[0, 0, 0], [1e-8, 0, 0], [0, 1e-8, -1e-8], [1e-300, 0, 0],
                              [1.0, 0, 0], [0, 0, np.nextafter(1.0, 0)], [3.0, 0, 0], [0, 0, -3.1]])
_TARGETS = [np.array(p) for p in ([0.3, -0.2, 2.0], [-0.6, 0.5, 3.0], [1.6, 1.6, 2.0], [-1.6, 1.6, 2.0])]


def keep_in_front(meta, inputs):
    """After the special-points test replaced R by Exp of its special rotation vectors:
    set U to those rotations too (kernels with U, keeping w), and re-place the line in
    front of the camera (t ← P − R·p0, P the first of four fixed camera points whose ray is
    ≥ 17° from the line; end points re-observed with fixed ±1.5 px offsets)."""
    x = {name: np.array(v, dtype=float, copy=True) for name, v in inputs.items()}
    if "U" in x:
        x["U"] = np.stack([N.so3_exp(v) for v in SPECIAL_ROTATIONS[:len(x["U"])]])
    if "x_s" in x:
        L = orthonormal_to_plucker(x["U"], x["w"])
        for s in range(len(L)):
            R, d_c = x["R"][s], x["R"][s] @ L[s, 3:]
            P = _target(_TARGETS, d_c)
            p0 = np.cross(L[s, 3:], L[s, :3]) / (L[s, 3:] @ L[s, 3:])
            x["t"][s] = P - R @ p0
            x["x_s"][s], x["x_e"][s] = _end_points(P, d_c, x["intrinsics"][s], 0.3,
                                                   np.array([[1.5, -1.5], [-1.5, 1.5]]))
    return x


def _plucker(meta, inputs):
    return inputs["L"] if "L" in inputs else orthonormal_to_plucker(inputs["U"], inputs["w"])


def reference(meta, inputs):
    """The kernel's output from the independent constructions above."""
    name = meta["name"]
    if name == "OrthonormalToPlucker":
        return orthonormal_to_plucker(inputs["U"], inputs["w"])
    if name == "PluckerToOrthonormal":
        return plucker_to_orthonormal(inputs["L"])[0]
    L = _plucker(meta, inputs)
    if name.startswith("PluckerTransform"):
        P, delta = camera_point_and_direction(L, inputs["R"], inputs["t"])
        return np.concatenate([np.cross(P, delta), delta], axis=-1)
    return line_residual(L, inputs["R"], inputs["t"], inputs["intrinsics"], inputs["x_s"], inputs["x_e"])


def _moment_terms(L, t):
    """Size of the terms m_c = R·m + t × R·d is summed from: |m|₁ + |t|₁·|d|₁."""
    return np.abs(L[:, :3]).sum(axis=1) + np.abs(t).sum(axis=1) * np.abs(L[:, 3:]).sum(axis=1)


def scale(meta, inputs):
    """S per sample, the size of the terms the output is computed from (rounding ≈ ε·S).

    OrthonormalToPlucker: 3·|w|₁ — L_i = Σ_k U_ik·w, and the FD's U·Exp(δθ) is three
    products per entry. PluckerToOrthonormal: 1 (entries of unit vectors). PluckerTransform:
    |d|₁ + |m|₁ + |t|₁·|d|₁. Residual: a rounding δm ≈ ε·M in m_c (M = |m|₁ + |t|₁·|d|₁)
    moves the numerator x̃ᵀK_L·m_c by ε·M·(fy·(|u| + cx) + fx·(|v| + cy) + fx·fy), divided by
    |(l1, l2)| = |(fy·m_c1, fx·m_c2)|: S = that ratio (pixels), for the larger end point."""
    name = meta["name"]
    if name == "OrthonormalToPlucker":
        return 3.0 * np.abs(inputs["w"]).sum(axis=1)
    if name == "PluckerToOrthonormal":
        return np.ones(len(inputs["L"]))
    L = _plucker(meta, inputs)
    M = _moment_terms(L, inputs["t"])
    if name.startswith("PluckerTransform"):
        return M + np.abs(L[:, 3:]).sum(axis=1)
    k = inputs["intrinsics"]
    l = image_line(L, inputs["R"], inputs["t"], k)       # = K_L·m_c: l1 = fy·m_c1, l2 = fx·m_c2
    x = np.maximum(np.abs(inputs["x_s"]), np.abs(inputs["x_e"]))
    gain = k[:, 1] * (x[:, 0] + np.abs(k[:, 2])) + k[:, 0] * (x[:, 1] + np.abs(k[:, 3])) + k[:, 0] * k[:, 1]
    return M * gain / np.hypot(l[:, 0], l[:, 1])


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    name = meta["name"]
    cases = []
    if name.startswith("LineReprojection"):
        # through the camera centre: m = 0 (w = (0, 1)), camera at the world origin
        x = dict(base, U=np.eye(3), w=np.array([0.0, 1.0]), R=np.eye(3), t=np.zeros(3))
        cases.append(B.Case(name, "line through the camera centre", x, B.residual_not_finite))
        # in the principal plane Z = 0, missing the centre: m = (0, 0, −1), d = (1, 0, 0)
        U = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])   # [m̂, d̂, m̂ × d̂]
        x = dict(base, U=U, w=np.array([1.0, 1.0]) / math.sqrt(2.0), R=np.eye(3), t=np.zeros(3))
        cases.append(B.Case(name, "line in the principal plane", x, B.residual_not_finite))
    elif name == "PluckerToOrthonormal":
        def u_nan_w_finite(meta, inputs, outputs, f32=False):
            U, w = outputs
            assert np.isnan(U).any(), U
            assert np.all(np.isfinite(w)), w
        for label, L in (("m = 0 (line through the origin)", [0, 0, 0, 0.3, -0.4, 1.2]),
                         ("d = 0", [0.3, -0.4, 1.2, 0, 0, 0])):
            cases.append(B.Case(name, label, dict(base, L=np.array(L, dtype=float)), u_nan_w_finite))

        def w_not_finite(meta, inputs, outputs, f32=False):
            assert not np.all(np.isfinite(outputs[1])), outputs[1]
        cases.append(B.Case(name, "L = 0", dict(base, L=np.zeros(6)), w_not_finite))
    elif name == "OrthonormalToPlucker":
        U = np.array([[2.0, 0.5, -1.0], [0.3, 3.0, 0.2], [-0.7, 0.1, 1.5]])     # not a rotation
        cases.append(B.Case(name, "U not a rotation, w not unit", dict(base, U=U, w=np.array([3.0, -4.0])),
                          B.all_finite))
    elif name.startswith("PluckerTransform"):
        R = np.array([[2.0, 0.5, -1.0], [0.3, 3.0, 0.2], [-0.7, 0.1, 1.5]])
        L = np.array([1.0, 2.0, 3.0, 0.5, 0.5, 0.5])                           # m not ⊥ d
        cases.append(B.Case(name, "R not a rotation, L off the Klein quadric", dict(base, R=R, L=L), B.all_finite))
    return cases


# --- the audit of the notes' §6 (py_tests/test_audit_families.py; py_tests/audit_pins.py) ---
AUDIT_PINS = (
    ("line.eq127", "correct", "L = [m; d], the order every line kernel reads"),
    ("line.eq128", "dimension", "top-right block tᵀR_cw is 1×3 where [t]×R_cw (3×3) belongs; R, 0, R right"),
    ("line.eq129", "correct", "K_L·m_c with K_L = [[f_y,0,0],[0,f_x,0],[−f_y c_x, −f_x c_y, f_x f_y]]"),
    ("line.eq130", "correct", "det(K)·K⁻ᵀ for K = [[f_x,0,c_x],[0,f_y,c_y],[0,0,1]] (the text's K is garbled)"),
    ("line.eq131", "correct", "[x_sᵀl, x_eᵀl]/√(l_1² + l_2²), x homogeneous"),
    ("line.eq133", "correct", "[m_w | d_w] = U·[[w_1,0],[0,w_2],[0,0]] for the unit-norm representative"),
    ("line.eq134", "typo", "W's last form [[|m|,|d|],[−|d|,|m|]]/… is Wᵀ: entries [3,4], [4,3] have the wrong sign"),
    ("line.eq135", "dimension", "[w_1u_1ᵀ w_2u_2ᵀ] is a 1×6 row; L_w is a 6-vector (values right)"),
    ("line.eq137", "correct", "each arg min's objective is one term ‖e_l‖² = e_lᵀe_l"),
    ("line.eq140", "correct", "JΔ𝒳 = J_θΔδ_θ + J_ξΔδ_ξ with J = [J_θ, J_ξ], e_l's first-order expansion"),
    ("line.eq142", "inconsistent", "line 2's b is the column Jᵀe, but eq 26 defines b = eᵀΩJ, a row"),
    ("line.eq143", "correct", "J = [J_θ, J_ξ] is ∂e/∂[δ_θ, δ_ξ] with both updated together"),
    ("line.eq144", "dimension", "the chain is right, but eqs 147/148/149 state 3×3, 2×4, 6×1 for 6×6, 6×4, 6×6"),
    ("line.eq145", "typo", "∂/∂l_1 needs l_1·x_sᵀl/(l_1² + l_2²), printed over √(l_1² + l_2²): 4 entries"),
    ("line.eq146", "dimension", "printed 3×4 with f_y, f_x, 1 in column 0; [K_L, 0] is 3×6"),
    ("line.eq147", "dimension", "stated 3×3 with undefined x_c, y_c; ∂L_c/∂L_w is the 6×6 line transform"),
    ("line.eq148", "dimension", "2×3 times 4×4 cannot be formed; stated 2×4, ∂L_w/∂δ_θ is 6×4"),
    ("line.eq149", "dimension", "stated 6×1, printed 6×3 in sin θ, cos θ; ∂L_c/∂δξ is 6×6"),
)

# the wrong entries, notes vs derived
AUDIT_ENTRIES = {
    "line.eq134": [[3, 4], [4, 3]],                          # the two swapped signs
    "line.eq145": [[0, 0], [0, 1], [1, 0], [1, 1]],          # the four l·x terms; the "1" column is right
    "line.eq146": [[1, 0], [1, 1], [2, 0], [2, 1], [2, 2]],  # column 0 and the missing entries
    "line.eq148": [[0, 0], [1, 1]],                          # the first factor drops w
}

AUDIT_EXPLAINS = {
    "line.eq146": ("3×4, the derived 3×6",),
    "line.eq147": ("R^{3×3}", "6×6", "x_c is read as t0"),   # compared with the top-left block
    "line.eq148": ("cannot be formed", "R^{2×4}", "6×4", "4×4"),
    "line.eq149": ("R^{6×1}", "6×3"),                        # the rotation columns
    "line.eq128": ("printed 1×3 where the derived one is 3×3",),
    # the chain is right and the sizes are not (with the printed factors it cannot be formed)
    "line.eq144": ("∂L_c/∂L_w (eq 147) is stated R^{3×3} but is 6×6",
                   "∂L_w/∂δ_θ (eq 148) is stated R^{2×4} but is 6×4",
                   "∂L_c/∂δ_ξ (eq 149) is stated R^{6×1} but is 6×6",
                   "The values are right", "Se3Left", "cannot be formed"),
    "line.eq135": ("1×6", "values are right"),               # values right, but a row
}

AUDIT_MUTATIONS = (("130", (2, 1)), ("133", (1, 1)), ("131", (0, 0)),
                   ("145", (0, 2), "eq 145 is a typo already: its four wrong entries stay listed"))

AUDIT_UNREAD = (("147", "x_c"),)     # without reading x_c, y_c


def audit_eq134_signs_and_the_first_form(findings):
    f = findings["line.eq134"]
    assert f["entries"][0]["derived"].startswith("-") and not f["entries"][0]["notes"].startswith("-")
    # U (line 1) and W's first form (line 2) are right, its last form (line 3) has the swapped signs
    assert [(l["index"], l["verdict"]) for l in f["lines"]] == [(1, "correct"), (2, "correct"), (3, "typo")]


def audit_eq134_last_form_is_the_transpose(notes):
    # The remark "the last form is Wᵀ": printed W + derived W is diagonal-only (Wᵀ + W = 2w_1·I).
    from derive import audit
    printed = notes._eq134_W_last()
    derived = notes._orthonormal_from_plucker()[3:5, 3:5]
    assert all(audit.symbolic_zero(e) for e in printed - derived.T)


def audit_eq145_lists_the_four_lx_terms(findings):
    f = findings["line.eq145"]
    assert all("x_s·l" in e["notes"] or "x_e·l" in e["notes"] for e in f["entries"])
    assert all("(3/2)" in e["derived"] for e in f["entries"])


def audit_eq145_would_be_right_with_the_distance(notes):
    # The remark: with x_sᵀl read as d_s = x_sᵀl/√(l1² + l2²) every entry is right.
    import sympy as sp
    from derive import audit
    n = sp.sqrt(notes.l[0] ** 2 + notes.l[1] ** 2)
    as_distance = notes._eq145().xreplace({notes.xs_l: notes.X_s.dot(notes.l) / n,
                                           notes.xe_l: notes.X_e.dot(notes.l) / n})
    assert all(audit.symbolic_zero(e) for e in as_distance - notes._de_dl())


def audit_eq146_derived_entries(findings):
    f = findings["line.eq146"]
    assert [e["derived"] for e in f["entries"]] == ["0", "f_x", "-c_x*f_y", "-c_y*f_x", "f_x*f_y"]


def audit_eq146_correct_factor_is_K_L_and_zeros(notes):
    import sympy as sp
    assert notes._dl_dLc() == notes._line_intrinsics().row_join(sp.zeros(3, 3))


def audit_eq147_is_compared_with_the_top_left_block(findings):
    assert len(findings["line.eq147"]["entries"]) == 9


def audit_eq148_first_factor_drops_w(findings):
    assert [e["derived"] for e in findings["line.eq148"]["entries"]] == ["w_1", "w_2"]


def audit_eq148_derived_factor_closed_form(notes):
    # The remark's closed form of ∂L_w/∂δ_θ (6×4), and that it is the chain of the two parts.
    import sympy as sp
    u1, u2, u3, w1, w2 = notes.u1, notes.u2, notes.u3, notes.w_1, notes.w_2
    z = sp.zeros(3, 1)
    closed = sp.Matrix.vstack(sp.Matrix.hstack(z, -w1 * u3, w1 * u2, -w2 * u1),
                              sp.Matrix.hstack(w2 * u3, z, -w2 * u1, w1 * u2))
    J = notes._orthonormal_J_line()
    assert (J - closed).expand() == sp.zeros(6, 4)
    assert (notes._dLw_dUW() * notes._dUW_ddelta() - J).expand() == sp.zeros(6, 4)


def audit_eq149_lists_the_rotation_columns(findings):
    f = findings["line.eq149"]
    assert f["evidence"]["symbolic_zero"] is False
    assert all(0 <= e["index"][1] < 3 for e in f["entries"]) and len(f["entries"]) >= 12


def audit_eq149_derived_factor_closed_form(notes):
    # The remark: for T ← Exp(δξ)·T, ∂L_c/∂δξ = [[−[m_c]×, −[d_c]×], [−[d_c]×, 0]].
    import sympy as sp
    from derive import lie
    m_c, d_c = notes.m_c, notes.d_c
    closed = sp.Matrix.vstack(sp.Matrix.hstack(-lie.hat(m_c), -lie.hat(d_c)),
                              sp.Matrix.hstack(-lie.hat(d_c), sp.zeros(3, 3)))
    bindings = notes._level_bindings()
    resolve = lambda M: M.xreplace(bindings).xreplace(bindings).expand()   # noqa: E731
    assert resolve(notes._transform_J_pose("Left") - closed) == sp.zeros(6, 6)


def audit_eq128_other_blocks_are_right(findings):
    f = findings["line.eq128"]
    assert f["explanation"].count("equals the derived one") == 3
    assert f["evidence"]["symbolic_zero"] is True


def audit_eq128_with_the_hat_would_be_right(notes):
    # The remark: read tᵀ as t^∧ = [t]× and the printed matrix is ∂L_c/∂L_w.
    import sympy as sp
    from derive import lie
    hat = sp.Matrix.vstack(sp.Matrix.hstack(notes.R, lie.hat(notes.t) * notes.R),
                           sp.Matrix.hstack(sp.zeros(3, 3), notes.R))
    assert (hat - notes._transform_J_L()).expand() == sp.zeros(6, 6)


def audit_eq144_first_sentence_names_no_value_problem(findings):
    text = findings["line.eq144"]["explanation"]
    assert "eq 145" not in text.split(".")[0] and "eq 146" not in text.split(".")[0]


def audit_a_broken_block_is_caught(notes, points, formula):
    import dataclasses
    from derive import audit
    f = formula("128")
    parts = tuple(dataclasses.replace(p, printed=(lambda: -notes.R)) if "bottom-right" in p.name else p
                  for p in f.parts)
    finding, _ = audit.audit_formula(dataclasses.replace(f, parts=parts), notes.CONTEXT, points)
    assert finding["verdict"] == "dimension" and len(finding["entries"]) == 9
    assert finding["evidence"]["symbolic_zero"] is False


def audit_an_unformable_print_needs_parts(notes, points, formula):
    import dataclasses

    import pytest
    from derive import audit
    from derive.notes import TranscriptionError
    f = dataclasses.replace(formula("148"), parts=())
    with pytest.raises(TranscriptionError, match=r"line\.eq148: the printed expression cannot be formed"):
        audit.audit_formula(f, notes.CONTEXT, points)


def audit_samples_are_consistent_lines_in_front_of_the_camera(notes, points):
    v = {s: np.asarray(a) for s, a in points.items()}
    col = lambda syms: np.stack([v[s] for s in syms], axis=1)   # noqa: E731
    m_w, d_w, m_c, d_c, l = (col(notes.m_w), col(notes.d_w), col(notes.m_c), col(notes.d_c),
                             col(notes.l))
    U = np.stack([col(notes.U[:, j]) for j in range(3)], axis=2)
    R = np.stack([col(notes.R[:, j]) for j in range(3)], axis=2)
    t = col(notes.t)
    assert np.allclose(np.sum(m_w * d_w, axis=1), 0) and np.allclose(np.sum(m_c * d_c, axis=1), 0)
    assert np.allclose(np.sum(m_w**2 + d_w**2, axis=1), 1)
    assert np.allclose(U @ np.transpose(U, (0, 2, 1)), np.eye(3)) and np.allclose(np.linalg.det(U), 1)
    assert np.allclose(np.linalg.det(R), 1)
    assert np.allclose(v[notes.w_1] ** 2 + v[notes.w_2] ** 2, 1) and np.all(v[notes.w_1] > 0)
    assert np.allclose(U[:, :, 0] * v[notes.w_1][:, None], m_w)
    # The transform and the projection hold although the sampler uses neither formula.
    Rd = np.einsum("nij,nj->ni", R, d_w)
    assert np.allclose(d_c, Rd) and np.allclose(m_c, np.einsum("nij,nj->ni", R, m_w) + np.cross(t, Rd))
    fx, fy, cx, cy = (v[s] for s in (notes.f_x, notes.f_y, notes.c_x, notes.c_y))
    assert np.allclose(l[:, 0], fy * m_c[:, 0]) and np.all(np.abs(fx - fy) > 1e-6)
    assert np.all(l[:, 0] ** 2 + l[:, 1] ** 2 > 0)
    # The observed end points lie within a few pixels of the projected line.
    for x, y in ((notes.x_s, notes.y_s), (notes.x_e, notes.y_e)):
        distance = (v[x] * l[:, 0] + v[y] * l[:, 1] + l[:, 2]) / np.hypot(l[:, 0], l[:, 1])
        assert np.all(np.abs(distance) < 15)
