"""Photometric family (notes §4, §8.2, §8.3): host-to-target warp, photometric error (the
caller samples the target image), photometric error with bilinear interpolation.

Everything here is computed with numeric.py and by hand, independently of derive/:

* a fixed, smooth synthetic target image (`image`, a sum of plane waves, values in
  ≈ [10, 245], gradients up to ≈ 11 per pixel), so I2 and ∇I2 are those of a real
  function of p2 and the finite differences can re-sample it (`resample`);
* the warp in its textbook form p2 = π(R·(K⁻¹[p1; 1]/ρ) + t) for ρ > 0 and the
  limit π(R·K⁻¹[p1; 1]) for a point at infinity (ρ = 0);
* bilinear interpolation in its textbook form Σ (1 − a)(1 − b)·I00 + ….
"""

import numpy as np

from .. import bad_inputs as B
from .. import numeric as N

# --- the synthetic target image ------------------------------------------------------------
# I(u, v) = 128 + Σ_k a_k·sin(2π·(u cos θ_k + v sin θ_k)/λ_k + φ_k). Wavelengths 30–160 px:
# smooth on the scale of the FD steps (p2 moves by ≲ 0.05 px), yet the image varies
# from pixel to pixel like a textured scene; max |∇I| = Σ a_k·2π/λ_k ≈ 11 per px.
_A = np.array([50.0, 30.0, 20.0, 12.0])
_LAMBDA = np.array([160.0, 90.0, 55.0, 30.0])
_THETA = np.array([0.3, 1.9, -0.8, 2.6])
_PHI = np.array([0.1, 1.3, 2.2, -0.7])
_DIR = np.stack([np.cos(_THETA), np.sin(_THETA)], axis=1) * (2 * np.pi / _LAMBDA)[:, None]


def image(p):
    """Intensity and gradient [∂I/∂u, ∂I/∂v] of the synthetic target image at pixels p (..., 2)."""
    p = np.asarray(p, dtype=float)
    phase = p @ _DIR.T + _PHI                        # (..., 4)
    value = 128.0 + np.sin(phase) @ _A
    grad = (np.cos(phase) * _A) @ _DIR               # (..., 2)
    return value, grad


# --- the warp, independently ---------------------------------------------------------------
def _ray(p1, k):
    """K⁻¹·[u, v, 1] (..., 3)."""
    return np.stack([(p1[..., 0] - k[..., 2]) / k[..., 0], (p1[..., 1] - k[..., 3]) / k[..., 1],
                     np.ones(p1.shape[:-1])], axis=-1)


def warp(inputs):
    """p2 for every sample: π(R·X_host + t) with X_host = K⁻¹[p1; 1]/ρ, or π(R·K⁻¹[p1; 1])
    when ρ = 0 (the direction, the limit for a point at infinity)."""
    R, t, p1, rho, k = (np.asarray(inputs[n], dtype=float) for n in ("R", "t", "p1", "rho", "intrinsics"))
    ray = _ray(p1, k)
    at_inf = rho == 0
    safe = np.where(at_inf, 1.0, rho)
    X_host = ray / safe[..., None]
    Xc = np.einsum("...ij,...j->...i", R, X_host) + np.where(at_inf[..., None], 0.0, t)
    return N.project(Xc, k)


def _bilinear(corner, patch, p2):
    a = p2[..., 0] - corner[..., 0]
    b = p2[..., 1] - corner[..., 1]
    return ((1 - a) * (1 - b) * patch[..., 0] + a * (1 - b) * patch[..., 1]
            + (1 - a) * b * patch[..., 2] + a * b * patch[..., 3])


def _patch(corner):
    return np.stack([image(corner + np.array(o, dtype=float))[0]
                     for o in ((0, 0), (1, 0), (0, 1), (1, 1))], axis=-1)


def _fill_samples(inputs, rng=None):
    """I2, ∇I2 (sampled at the current p2), corner = floor(p2) and its patch, I1."""
    p2 = warp(inputs)
    I2, grad = image(p2)
    corner = np.floor(p2)
    out = dict(inputs, I2=I2, grad_I2=grad, corner=corner, patch=_patch(corner))
    if rng is not None:
        # host intensity: the target's plus noise and a brightness change of a few levels
        out["I1"] = np.clip(I2 + rng.normal(scale=6.0, size=I2.shape), 0.0, 255.0)
    return out


# --- the sampler ---------------------------------------------------------------------------
_SIZES = np.array([[640, 480], [752, 480], [1280, 720], [320, 240], [1920, 1080], [1024, 768]])


def _in_front(Xs, fov=1.2):
    """The scaled target point ρ·X' is in front (Z' > 0.05·|X'|) and inside the field of view
    |X'/Z'|, |Y'/Z'| ≤ fov."""
    z = Xs[:, 2]
    return (z > 0.05 * np.linalg.norm(Xs, axis=1)) & (np.abs(Xs[:, 0]) <= fov * z) & (np.abs(Xs[:, 1]) <= fov * z)


def sample(meta, n, rng):
    """Image sizes from 320×240 to 1920×1080 with cx, cy within ±10% of the centre,
    fx = width·[0.45, 1.1] and fx ≠ fy (fy/fx ∈ [0.9, 0.995] ∪ [1.005, 1.1]); host pixels
    uniform over the whole image (its four corners included); inverse depths log-uniform
    from 1/0.3 to 1/100, and 1 in 8 exactly 0 (a point at infinity); rotations from
    numeric.rotation_vectors (0, 1e-12, 1e-8, …, 3 rad). A small baseline (|t_i| ≤ 1 m)
    where the point then lies in front of the target camera (Z' ≥ 0.25 m, |X'/Z'|,
    |Y'/Z'| ≤ 1.2, ρ-curvature κ ≤ 20, see below); else t puts it at a random place in
    front, at ½–2× the host depth. Points at infinity get their rotation halved until
    their direction is in front. The image terms come from the synthetic `image`."""
    size = _SIZES[rng.integers(0, len(_SIZES), size=n)].astype(float)
    fx = size[:, 0] * rng.uniform(0.45, 1.1, n)          # horizontal field of view ≈ 50°–100°
    fy = fx * np.where(rng.random(n) < 0.5, rng.uniform(0.9, 0.995, n), rng.uniform(1.005, 1.1, n))
    k = np.stack([fx, fy, size[:, 0] / 2 * rng.uniform(0.9, 1.1, n),
                  size[:, 1] / 2 * rng.uniform(0.9, 1.1, n)], axis=1)
    p1 = rng.uniform(0.0, 1.0, size=(n, 2)) * size
    p1[1:5] = [[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]] * size[1:5]   # image corners
    rho = 1.0 / np.exp(rng.uniform(np.log(0.3), np.log(100.0), n))
    w = N.rotation_vectors(rng, n, 3.0)
    angle = np.linalg.norm(w, axis=1)
    # Points at infinity: 1 in 8, and two among the first samples. Not under a rotation
    # below 1e-2 rad: there p2 = p1 + O(angle) and J_intrinsics = O(angle) → 0, the
    # degenerate case the property tests pin instead (the mutation test needs every
    # sample's entry to be clearly nonzero).
    rho[((rng.random(n) < 0.125) | np.isin(np.arange(n), [8, 16])) & (angle >= 1e-2)] = 0.0
    R = np.stack([N.so3_exp(v) for v in w])
    ray = _ray(p1, k)
    # points at infinity: the direction R·ray must be in front of the target camera
    for s in np.nonzero(rho == 0)[0]:
        for _ in range(60):     # ends: R → I, and |ray_x|, |ray_y| ≤ 1.23 (fx ≥ 0.45·width)
            if _in_front((R[s] @ ray[s])[None], fov=1.5)[0]:
                break
            w[s] *= 0.5
            R[s] = N.so3_exp(w[s])
    t = rng.uniform(-1.0, 1.0, size=(n, 3))
    Xs = np.einsum("nij,nj->ni", R, ray) + rho[:, None] * t
    # ρ-curvature κ = |t|/|ρZ'| (p2 is a ratio of functions linear in ρ with slope t over
    # ρZ'): the FD step h = 1e-5 in ρ leaves a truncation error ≈ (hκ)⁴/480 relative
    # after Richardson; κ ≤ 20 keeps it below 1e-16. (Measured: κ = 68 gave 1.3× the
    # tolerance.) Large rotations need baselines of the order of the depth, |t| ≈ 1/ρ,
    # so those samples keep ρ ≥ 0.05-ish (depth ≲ 20 m).
    KAPPA = 20.0
    kappa = np.linalg.norm(t, axis=1) / np.abs(Xs[:, 2])
    bad = (rho > 0) & ~(_in_front(Xs) & (Xs[:, 2] >= 0.25 * rho) & (kappa <= KAPPA))
    for s in np.nonzero(bad)[0]:
        # the point seen at a random place in front, at ½–2× the host depth (≥ 0.25 m)
        m = np.exp(rng.uniform(np.log(0.5), np.log(2.0)))
        d = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.6, 0.6), 1.0])
        for _ in range(60):
            depth = max(m / rho[s], 0.25)
            t[s] = d * depth - R[s] @ (ray[s] / rho[s])
            if np.linalg.norm(t[s]) <= KAPPA * rho[s] * depth:
                break
            rho[s] *= 1.25           # t scales as 1/ρ, ρZ' stays: κ falls as 1/ρ
    values = _fill_samples({"R": R, "t": t, "p1": p1, "rho": rho, "intrinsics": k}, rng)
    return {i["name"]: values[i["name"]] for i in meta["inputs"]}


# --- hooks of py_tests/test_kernels_fd.py ----------------------------------------------------
def resample(meta, inputs, moved):
    """PhotometricError: the caller samples I2 and ∇I2 at the current p2, and the kernel's
    Jacobians are documented exact for that local linear model of the image, so the FD
    evaluates e at x ⊞ δ with I2 ← I2 + ∇I2·(p2(x ⊞ δ) − p2(x)) (∇I2 kept). Its derivative
    is −∇I2·∂p2/∂δ exactly — the contract. (The synthetic image itself, re-sampled, would
    add its own curvature to the FD: with |∂p2/∂ρ| up to 3e4 px and 30 px waves, a
    truncation of (h·2π/λ·|J|)⁴ ≈ 1e-7 relative, far above rounding.) The bilinear
    kernel's corner and patch are inputs it extrapolates from: kept fixed."""
    if "grad_I2" not in inputs:
        return moved
    dp = warp(moved) - warp(inputs)
    return dict(moved, I2=inputs["I2"] + np.sum(inputs["grad_I2"] * dp, axis=-1))


def keep_in_front(meta, inputs):
    """After the special-points test replaced R: re-place each point in front of the target
    camera: a point at infinity gets the host pixel whose direction is (0.3, −0.2, 2.0) in
    the target, if that is in front of the host; otherwise (and for every finite point)
    ρ ← max(ρ, 0.25) and t ← (0.3, −0.2, 2.0)·(0.5/ρ) − R·X_host. Then the image terms are
    re-sampled at the new p2."""
    x = {k: np.array(v, dtype=float, copy=True) for k, v in inputs.items()}
    n = len(x["R"])
    target = np.array([0.3, -0.2, 2.0])
    for s in range(n):
        k, R = x["intrinsics"][s], x["R"][s]
        if x["rho"][s] == 0:
            d = R.T @ target                       # host direction of the target ray
            if d[2] > 0.2 * np.linalg.norm(d):
                x["p1"][s] = [k[0] * d[0] / d[2] + k[2], k[1] * d[1] / d[2] + k[3]]
                continue
        # the target point at depth 1/ρ; ρ ≥ 0.25 keeps κ = |t|/|ρZ'| ≤ ~10 (see sample)
        x["rho"][s] = max(x["rho"][s], 0.25)
        X_host = _ray(x["p1"][s], k) / x["rho"][s]
        x["t"][s] = target * (0.5 / x["rho"][s]) - R @ X_host
    out = _fill_samples(x)
    return {name: out[name] for name in inputs}


# --- reference residual and scale --------------------------------------------------------------
def reference(meta, inputs):
    if meta["name"] == "HostToTargetWarp":
        return warp(inputs)
    if "patch" in inputs:
        return (inputs["I1"] - _bilinear(inputs["corner"], inputs["patch"], warp(inputs)))[:, None]
    return (inputs["I1"] - inputs["I2"])[:, None]


def warp_scale(inputs):
    """Size of the terms p2 is computed from: the pixels and principal point, and
    f·(|K⁻¹[p1; 1]| + ρ|t| + |ρX'|)/|ρZ'| (the projection of the scaled point)."""
    k, p1, rho, R, t = (np.asarray(inputs[n], dtype=float) for n in ("intrinsics", "p1", "rho", "R", "t"))
    ray = _ray(p1, k)
    Xs = np.einsum("nij,nj->ni", R, ray) + rho[:, None] * t
    size = np.linalg.norm(ray, axis=1) + rho * np.linalg.norm(t, axis=1) + np.linalg.norm(Xs, axis=1)
    return (np.abs(p1).max(axis=1) + np.abs(k[:, 2:]).max(axis=1)
            + np.abs(k[:, :2]).max(axis=1) * size / np.abs(Xs[:, 2]))


def scale(meta, inputs):
    """S per sample. Warp: warp_scale. PhotometricError: |I1| + |I2| + |∇I2|₁·warp_scale
    (its FD moves I2 along the image; an error δp2 in p2 is ∇I2·δp2 in e). Bilinear:
    |I1| + 2·max|patch| + max|Δpatch|·(warp_scale + |corner|) (a = p2 − corner, then
    products with the patch differences)."""
    S = warp_scale(inputs)
    if meta["name"] == "HostToTargetWarp":
        return S
    if "patch" in inputs:
        patch = inputs["patch"]
        spread = patch.max(axis=1) - patch.min(axis=1)
        return (np.abs(inputs["I1"]) + 2 * np.abs(patch).max(axis=1)
                + spread * (S + np.abs(inputs["corner"]).max(axis=1)))
    return np.abs(inputs["I1"]) + np.abs(inputs["I2"]) + np.abs(inputs["grad_I2"]).sum(axis=1) * S


def _warp_jacobian_sizes(inputs):
    """Bounds on the warp's Jacobians and on the terms they are computed from, per sample:
    r = |ρX'|/|ρZ'| (≥ 1), f = max(fx, fy):
    J_pose ≲ f·(1 + r²) + f·ρ·(1 + r)/|ρZ'|,  J_rho ≲ f·|t|·(1 + r)/|ρZ'|,
    J_intrinsics ≲ 1 + r + warp_scale/f (∂p2/∂fx = X/Z − (u1 − cx)/fx·…)."""
    k, p1, rho, R, t = (np.asarray(inputs[n], dtype=float) for n in ("intrinsics", "p1", "rho", "R", "t"))
    Xs = np.einsum("nij,nj->ni", R, _ray(p1, k)) + rho[:, None] * t
    z = np.abs(Xs[:, 2])
    r = np.linalg.norm(Xs, axis=1) / z
    f = np.abs(k[:, :2]).max(axis=1)
    return {"J_pose": f * (1 + r * r) + f * rho * (1 + r) / z,
            "J_rho": f * np.linalg.norm(t, axis=1) * (1 + r) / z,
            "J_intrinsics": 1 + r + warp_scale(inputs) / np.abs(k[:, :2]).min(axis=1)}


def jacobian_scale(meta, inputs, name):
    """Term scale of a Jacobian for the float32 test, where its entries are differences of
    larger terms. Warp: J_intrinsics and J_rho (their entries cancel: ∂u2/∂cx is exactly 0
    at R = I, ρ = 0; t_x − X_s0·t_z/X_s2), not J_pose (its largest entry is the scale).
    PhotometricError: the same times |∇I2|₁. Bilinear: every Jacobian, times 2·max|patch|
    (the kernel forms the interpolated gradient as sums of patch values, ≈ 128, not of
    their differences, ≈ |∇I|), plus the fraction a = p2 − corner,
    formed from pixel coordinates of size warp_scale, which multiplies the patch's second
    difference |I00 − I10 − I01 + I11| in the interpolated gradient: float32 resolves p2
    to ε_f·|p2| ≈ 6e-5 px at 1000 px (measured: 6× the plain tolerance without it)."""
    sizes = _warp_jacobian_sizes(inputs)
    own = 0.0 if name == "J_pose" else sizes[name]
    if meta["name"] == "HostToTargetWarp":
        return own
    if "grad_I2" in inputs:
        return own * np.abs(inputs["grad_I2"]).sum(axis=1)
    patch = inputs["patch"]
    second = np.abs(patch[:, 0] - patch[:, 1] - patch[:, 2] + patch[:, 3])
    return (2 * np.abs(patch).max(axis=1) + second * warp_scale(inputs)) * sizes[name]


# --- boundary and bad inputs (py_tests/test_hardening_bad_input.py) ----------------------
# boundary_cases(meta, base): what the preconditions of the family's kernels name, for
# one valid sample `base` (py_tests/bad_inputs.py: the Case type, the checks, the generic cases).
def boundary_cases(meta, base):
    cases = []
    k = np.array([500.0, 480.0, 320.0, 240.0])
    p1 = np.array([k[2], k[3]])          # the principal point: K⁻¹[p1; 1] = (0, 0, 1) exactly
    for label, rho, tz, check in (("point at infinity rho = 0", 0.0, 0.5, B.all_finite),
                                  ("zero target depth", 0.5, -2.0,
                                   # e = I1 − I2 (I2 sampled by the caller) holds no warp
                                   B.jacobians_not_finite if "I2" in base else B.residual_not_finite),
                                  ("negative target depth", 0.5, -4.0, B.all_finite)):
        # R = I: the target depth is 1 + ρ·t_z, exactly 0 for ρ = 0.5, t_z = −2
        x = dict(base, R=np.eye(3), t=np.array([0.1, -0.05, tz]), p1=p1, rho=np.array(rho), intrinsics=k)
        if "corner" in x:
            x["corner"] = np.array([300.0, 200.0])
        cases.append(B.Case(meta["name"], label, x, check, fd=check is B.all_finite))
    return cases


# --- the audit of §4 and §8.2–8.3 (py_tests/test_audit_families.py; py_tests/audit_pins.py) --
AUDIT_PINS = (
    ("photometric.eq67", "correct", "π_k(π_h(X̃)) gives back p1, π_k(π_h(TX)) is the warp's p2"),
    ("photometric.eq68", "correct", "I1(p1) − I2(p2) is the kernel's e, in value and ∂/∂δξ"),
    ("photometric.eq70", "correct", "each arg min's objective is one term ‖e‖² = eᵀe = (I1 − I2)ᵀ(I1 − I2)"),
    ("photometric.eq73", "correct", "e + J·Δξ* is e(Exp(Δξ*)T) to first order, −∇I·dp2 along the twist"),
    ("photometric.eq75", "inconsistent", "line 2's b is the column Jᵀe, but eq 26 defines b = eᵀΩJ, a row"),
    ("photometric.eq77", "correct", "exp([Δξ*]×)·T is the SE3-left retraction"),
    ("photometric.eq78", "correct", "∂e/∂[R, t] entrywise: −∇I·∂p2/∂(r_ij, t), as the warp gives"),
    ("photometric.eq79", "correct", "I1(p1) does not depend on T: ∂e/∂T = ∂(−I2(π(X')))/∂T"),
    ("photometric.eq80", "convention", "the chain starts with +∂I/∂p2, eq 79 has −I2: ∇I·∂p2/∂ξ = −∂e/∂ξ"),
    ("photometric.eq81", "correct", "∂I2/∂p2 is the image gradient [∇I_u, ∇I_v]"),
    ("photometric.eq82", "correct", "∂(K̃p̃)/∂p̃ = K̃ = [[f, 0, c_x], [0, f, c_y]]"),
    ("photometric.eq83", "correct", "∂(X'/Z')/∂Z' = −X'/Z'², the constant 1 and W give zero row/column"),
    ("photometric.eq85", "correct", "∂e/∂ξ of eq 68's e under T ← Exp(δξ)T is the kernel's J_pose"),
    ("photometric.eq86", "correct", "lines 1–4 rename; T ← exp([Δξ]×)T is the SE3-left retraction"),
    ("photometric.eq89", "correct", "[1] Exp(ξ + Δξ) and [2] Exp(Δξ)·Exp(ξ) are the two retractions"),
    ("photometric.eq90", "correct", "exp(Δξ)exp(ξ) ≈ exp(ξ + J_l⁻¹Δξ) and exp(ξ + Δξ) ≈ exp(J_lΔξ)exp(ξ): the left BCH forms, to first order"),
    ("photometric.eq92", "correct", "X' ← Exp(δξ)X' gives [−[X']× I; 0 0], every printed line agrees"),
    ("photometric.eq94", "correct", "[ξ]×ᵏ = [[w]×ᵏ, [w]×ᵏ⁻¹v; 0, 0]: the 1/3! block is [w]×²v, as printed"),
    ("photometric.eq96", "typo", "f(1+X'²)/Z'² and −f(1+Y'²)/Z'² need Z'² for the 1 (eq 60's misprint)"),
    ("photometric.eq188", "inconsistent", "the chain misses π_k's direct dependence on c, as eq 190's text says"),
    ("photometric.eq189", "correct", "p1 = [u_1 v_1] is the warp's input pixel; p2 = [u_2 v_2] its output, u_2 = f_xũ_2 + c_x"),
    ("photometric.eq190", "inconsistent", "right with p1 homogeneous, [u_1, v_1, 1], but eq 189 defines p1 = [u_1 v_1] ∈ R²: K⁻¹p1 cannot be formed (lines 3–7)"),
    ("photometric.eq191", "typo", "row 2's '+1' belongs under ∂/∂c_y, not ∂/∂c_x"),
    ("photometric.eq193", "inconsistent", "line 4's K⁻¹p1 needs p1 homogeneous against eq 189's p1 ∈ R²; line 5 prints K⁻¹ 3×2 (dimension)"),
    ("photometric.eq194", "typo", "dividing by Z/Z' turns t/Z' into t/Z = ρt, not t/Z'"),
    ("photometric.eq195", "correct", "∂(A/C)/∂f_x = (r31ũ2 − r11)(u1 − c_x)/f_x²/C with 1/C = Z/Z'"),
    ("photometric.eq196", "typo", "[0,3] has a spurious '+1', [1,3] copies ũ_2, r_12 for ṽ_2, r_22"),
    ("photometric.eq197", "convention", "the chain starts with +∂I/∂p2: ∇I·∂p2/∂ρ = −∂e/∂ρ"),
    ("photometric.eq198", "correct", "eq 83 with ρ' = 1/Z'"),
    ("photometric.eq199", "typo", "lines 2–3 hold only with K⁻¹X̃'s X̃ (the nomenclature's point) read as the pixel p̃1"),
    ("photometric.eq200", "typo", "line 1's K⁻¹X̃ needs X̃ read as the pixel p̃1; −(X' − t)/ρ and the final line are right"),
    ("photometric.eq201", "correct", "f_x(ρ'(X'−t_x)·… ) collapses to −ρ⁻¹ρ'f_x(ũ2t_z − t_x)"),
)

# the misprinted entries, and only those
AUDIT_ENTRIES = {
    "photometric.eq96": [[0, 0], [0, 1]],
    "photometric.eq191": [[1, 2], [1, 3]],
    "photometric.eq194": [[0, 0], [1, 0]],
    "photometric.eq196": [[0, 3], [1, 3]],
    "photometric.eq188": [[0, 0], [0, 1], [0, 2], [0, 3]],
}

AUDIT_EXPLAINS = {
    "photometric.eq191": ("Eq 196's second line",),
    "photometric.eq96": ("sign",),
    "photometric.eq188": ("eq 191",),
    "photometric.eq80": ("every entry has the opposite sign",),      # sign-only conventions
    "photometric.eq197": ("every entry has the opposite sign",),
    # the K⁻¹ line is garbled in the notes
    "photometric.eq193": ("3×2", "cannot multiply [u_1, v_1, 1]",
                          "with the nomenclature's K⁻¹ = [[f_x⁻¹, 0, −f_x⁻¹c_x]"),
    # X̃ in K⁻¹X̃ is read as the host pixel
    "photometric.eq199": ("X̃_0 is read as u_1", "against the nomenclature's X̃ = [X, Y, Z]"),
    "photometric.eq200": ("X̃_0 is read as u_1", "against the nomenclature's X̃ = [X, Y, Z]"),
}

AUDIT_MUTATIONS = (("195", (1, 2)), ("198", (1, 2)), ("201", (1, 0)), ("83", (0, 2)), ("200", (2, 0)))

AUDIT_UNREAD = (("199", "X̃_0"),)    # without reading X̃ inside K⁻¹X̃ as the host pixel


def audit_eq191_plus_one_is_in_the_wrong_column(findings):
    from ..audit_pins import entry
    f = findings["photometric.eq191"]
    # [1,2] carries a +1 it should not have, [1,3] lacks one: both off by exactly 1.
    assert entry(f, [1, 2])["notes"].endswith("+ 1") and entry(f, [1, 2])["max_abs_diff"] == 1.0
    assert "+ 1" not in entry(f, [1, 3])["notes"] and entry(f, [1, 3])["max_abs_diff"] == 1.0


def audit_eq196_entries(findings):
    from ..audit_pins import entry
    f = findings["photometric.eq196"]
    assert entry(f, [0, 3])["max_abs_diff"] == 1.0            # a spurious +1, nothing else
    e13 = entry(f, [1, 3])
    assert "ũ_2" in e13["notes"] and "r_12" in e13["notes"]     # printed: the u row's terms
    assert "ṽ_2" in e13["derived"] and "r_22" in e13["derived"]  # derived: the v row's


def audit_eq194_has_t_over_z_prime_where_rho_t_belongs(findings):
    from ..audit_pins import entry
    f = findings["photometric.eq194"]
    for index in ([0, 0], [1, 0]):
        e = entry(f, index)
        assert "/Z'" in e["notes"] and "ρ" in e["derived"] and "Z'" not in e["derived"]


def audit_eq96_is_the_gradient_times_eq60s_matrix(findings):
    from ..audit_pins import entry
    f = findings["photometric.eq96"]
    assert "(X'**2 + 1)" in entry(f, [0, 1])["notes"] and "Z'**2" in entry(f, [0, 1])["derived"]


def audit_eq188_misses_exactly_the_direct_term(notes, points, formula):
    """Under the sign reading, notes − derived = −∇I·∂π_k/∂c|_p̃ = −∇I·[[ũ2, 0, 1, 0], [0, ṽ2, 0, 1]]."""
    import sympy as sp
    from derive import audit
    f = formula("188")
    sign = f.alternatives[0]
    c = audit.compare(f, sign, sp.Matrix(f.notes()), notes.CONTEXT, points)
    direct = sp.Matrix([[notes.g_u * notes.u_2t, notes.g_v * notes.v_2t, notes.g_u, notes.g_v]])
    bindings = audit._bindings(notes.CONTEXT, f, sign)
    direct, unbound = audit._resolve(direct, bindings, points)
    assert not unbound
    difference = c.resolve()                    # notes − derived, in the sampled variables
    for e, d in zip(c.entries, direct):
        assert audit.symbolic_zero(difference[e.index] + d) is True, e.index


def audit_eq80_and_eq188_check_the_stated_factor_shapes(notes, points, formula):
    # A wrong stated factor shape is a dimension finding.
    import dataclasses
    from derive import audit
    f = formula("188")
    factors = (f.factors[0], f.factors[1], f.factors[2],
               dataclasses.replace(f.factors[3], stated_shape=(4, 3)))
    finding, _ = audit.audit_formula(dataclasses.replace(f, factors=factors), notes.CONTEXT, points)
    assert finding["verdict"] == "dimension" and "∂X'/∂c is stated R^{4×3} but is 4×4" in finding["explanation"]


def audit_eq92_and_eq94_every_line_agrees(findings):
    # eq 92: five printed lines, the result at the end of line 5
    for fid, count in (("photometric.eq92", 5), ("photometric.eq94", 2)):
        lines = findings[fid]["lines"]
        assert len(lines) == count and all(l["verdict"] == "correct" for l in lines), lines


def audit_eq96_line2_is_the_product_of_its_factors(findings):
    # the chain and the product of eqs 81, 82, 83 and 92 are right (∇I·∂p2/∂δξ); the 1×6 is not
    lines = findings["photometric.eq96"]["lines"]
    assert [(l["index"], l["verdict"]) for l in lines] == [(1, "convention"), (2, "convention"), (3, "typo")]


def audit_eq196_line2_in_the_partials_is_right(findings):
    # line 1 only names the entries ∂u_2/∂f_x, …; line 2 (in the partials) holds, line 3 does not
    lines = findings["photometric.eq196"]["lines"]
    assert [(l["index"], l["verdict"]) for l in lines] == [(1, "correct"), (2, "correct"), (3, "typo")]


def audit_eq199_and_eq200_name_the_lines_that_misread_x_tilde(findings):
    verdicts = {fid: [(l["index"], l["verdict"]) for l in findings[fid]["lines"]]
                for fid in ("photometric.eq199", "photometric.eq200")}
    # eq 199: line 1 uses X̃ as the nomenclature's point; eq 200: line 2 and 3 have no X̃
    assert verdicts["photometric.eq199"] == [(1, "correct"), (2, "typo"), (3, "typo")]
    assert verdicts["photometric.eq200"] == [(1, "typo"), (2, "correct"), (3, "correct")]
    assert findings["photometric.eq200"]["final_line_correct"] is True


def audit_a_dropped_factor_is_caught(notes, points, formula):
    # Eq 195 [0,0] without its f_x⁻² (a plausible slip): caught, alone.
    from derive import audit
    from ..audit_pins import indices, with_entry
    broken = with_entry(formula("195"), (0, 0), lambda e: e * notes.f_x**2)
    finding, _ = audit.audit_formula(broken, notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and indices(finding) == [[0, 0]]


def audit_correcting_one_misprint_leaves_only_the_other(notes, points, formula):
    # Eq 196 with [1,3] as it should read: only [0,3] is left, the right entries stay unflagged.
    from derive import audit
    from ..audit_pins import indices, with_entry
    k = notes.Z / notes.Zp
    fixed = with_entry(formula("196"), (1, 3), lambda _: k * (notes.r[2, 1] * notes.v_2t - notes.r[1, 1]) + 1)
    finding, _ = audit.audit_formula(fixed, notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and indices(finding) == [[0, 3]]


def audit_a_wrong_series_block_is_caught(notes, points, formula):
    # Eq 94's 1/3! term with [w]×³v in its top-right block instead of [w]×²v.
    import dataclasses
    import sympy as sp
    from derive import audit, lie
    from ..audit_pins import indices
    f = formula("94")
    W = lie.hat(notes.w)
    wrong = (W * W * W * notes.v) / 6

    def builder():
        M = sp.Matrix(f.notes())
        M[12:15, 3] = wrong
        return M
    finding, _ = audit.audit_formula(dataclasses.replace(f, notes=builder), notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and indices(finding) == [[12, 3], [13, 3], [14, 3]]


def audit_sample_points_are_valid(notes, points):
    from derive import audit
    n = audit.SAMPLES
    R = np.stack([[points[notes.r[i, j]] for j in range(3)] for i in range(3)]).transpose(2, 0, 1)
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.all(points[notes.rho] > 0) and np.all(points[notes.Zp] > 0)
    assert np.all(np.abs(points[notes.f_x] - points[notes.f_y]) > 0)
    assert all(len(v) == n for v in points.values())


def audit_eq195_each_of_its_eight_lines_is_one_entry(findings):
    # eq 195 prints eight formulas, the entries of eq 192's 2×4, each compared on its own
    lines = findings["photometric.eq195"]["lines"]
    assert [l["index"] for l in lines] == list(range(1, 9))
    assert all(l["verdict"] == "correct" for l in lines)
    assert "(as row 0, column 2 of the whole)" in lines[2]["explanation"]
