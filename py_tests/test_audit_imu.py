"""The audit of the notes' §7 (IMU preintegration and measurement error): every verdict
pinned, with why, numeric spot checks that do not go through the audit engine, and proof
that a broken transcription flips a verdict.

Only this family is audited here (its own random stream from audit.SEED, as run_audit
does). Run: pytest py_tests/test_audit_imu.py
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from derive import audit, lie
from derive.notes import all_formulas, families, lambdify_closed_form
from derive.notes import imu as notes

_J_CORRECT = "the kernel's derivative for p ← p + δp, q ← q ⊗ Exp(δθ), v, b additive"

# (id, verdict, why — checkable by hand against the notes)
EXPECTED = [
    ("imu.eq150", "inconsistent", "γ ⊗ γ̂ is not a difference (≠ 1 at γ = γ̂) and b_ak − b̂_a is not z's b_ak+1 − b_ak; eq 156 has γ̂⁻¹ ⊗ γ"),
    ("imu.eq151", "correct", "solving each line for α, β, γ gives eq 152's observation"),
    ("imu.eq152", "correct", "α = R_kᵀ(p_k+1 − p_k − v_kΔt + ½gΔt²), β = R_kᵀ(v_k+1 − v_k + gΔt), γ = q_k⁻¹ ⊗ q_k+1 are the kernel's observation"),
    ("imu.eq153", "correct", "the integrands are β̂, R_t(â − b − n) and ½γ ⊗ [0, ω̂ − b_g − n_g], the step's rates at δt = 0"),
    ("imu.eq154", "convention", "the printed increment [1, ¼(ω_t + ω_t+1 − 2b_g)δt] is the first-order form of Exp(ω̄δt)"),
    ("imu.eq155", "correct", "ẑ's bias rows are 0: z − e = (b_k+1 − b_k) − (b_k+1 − b_k)"),
    ("imu.eq156", "correct", "z ⊖ ẑ with eq 152's z and eq 155's ẑ, rotation as γ̂⁻¹ ⊗ q_k⁻¹ ⊗ q_k+1"),
    ("imu.eq169", "dimension", "the printed e has a 4-row quaternion: its Jacobian is 16×32, not 15×32"),
    ("imu.eq170", "correct", "q ⊗ [1, ½δθ] and q ⊗ Exp(δθ) have the same derivative at δθ = 0"),
    ("imu.eq171", "correct", "[cos(θ/2), u sin(θ/2)] is the quaternion of exp([θ]×)"),
    ("imu.eq172", "correct", "[1, θ/2] is Exp(θ)'s first-order Taylor polynomial"),
    ("imu.eq173", "correct", "2 sin(θ/2)u = θ to first order; 2[·]_xyz is the kernel's e_θ"),
    ("imu.eq174", "correct", "the kernel's e, row for row (β and γ swapped as the text says)"),
    ("imu.eq175[0,0]", "correct", "∂(R_kᵀp_k+1 − R_kᵀp_k)/∂p_k = −R_kᵀ"),
    ("imu.eq175[0,1]", "correct", "R_kᵀ ← Exp(−δθ)R_kᵀ: δ(R_kᵀu) = [R_kᵀu]×δθ"),
    ("imu.eq175[1,0]", "correct", "e_θ does not depend on p_k"),
    ("imu.eq175[1,1]", "typo", "−[q_k+1⁻¹ ⊗ q_k]_L[γ̂]_R belongs: printed has no minus, γ for γ̂, q_k⁻¹ for q_k"),
    ("imu.eq175[2,0]", "correct", "e_β does not depend on p_k"),
    ("imu.eq175[2,1]", "typo", "[R_kᵀ(v_k+1 − v_k + gΔt)]× belongs; p_k+1 − p_k printed for v_k+1 − v_k"),
    ("imu.eq175[3,0]", "correct", "bias rows do not depend on the pose"),
    ("imu.eq175[3,1]", "correct", "the same"),
    ("imu.eq175[4,0]", "correct", "the same"),
    ("imu.eq175[4,1]", "correct", "the same"),
    ("imu.eq176[0,0]", "correct", "∂(−R_kᵀv_kΔt)/∂v_k = −R_kᵀΔt"),
    ("imu.eq176[0,1]", "correct", "α̂_c = α̂ + J^α_ba δb_a: −J^α_ba"),
    ("imu.eq176[0,2]", "correct", "−J^α_bg likewise"),
    ("imu.eq176[1,0]", "correct", "e_θ does not depend on v_k"),
    ("imu.eq176[1,1]", "correct", "γ̂ does not depend on b_a"),
    ("imu.eq176[1,2]", "correct", "2vec(Exp(−Jδb) ⊗ C) → −[C]_R,3×3·J at δb = 0"),
    ("imu.eq176[2,0]", "correct", "∂(−R_kᵀv_k)/∂v_k = −R_kᵀ"),
    ("imu.eq176[2,1]", "correct", "−J^β_ba"),
    ("imu.eq176[2,2]", "correct", "−J^β_bg"),
    ("imu.eq176[3,0]", "correct", "e_ba = b_ak+1 − b_ak"),
    ("imu.eq176[3,1]", "correct", "∂e_ba/∂b_ak = −I"),
    ("imu.eq176[3,2]", "correct", "e_ba does not depend on b_g"),
    ("imu.eq176[4,0]", "correct", "e_bg does not depend on v_k"),
    ("imu.eq176[4,1]", "correct", "nor on b_a"),
    ("imu.eq176[4,2]", "correct", "∂e_bg/∂b_gk = −I"),
    ("imu.eq177[0,0]", "correct", "∂(R_kᵀp_k+1)/∂p_k+1 = R_kᵀ"),
    ("imu.eq177[0,1]", "correct", "e_α does not depend on q_k+1"),
    ("imu.eq177[1,0]", "correct", "e_θ does not depend on p_k+1"),
    ("imu.eq177[1,1]", "dimension", "[C]_L is 4×4 in a 3×3 slot; its lower-right 3×3 block is right"),
    ("imu.eq177[2,0]", "correct", "e_β does not depend on p_k+1"),
    ("imu.eq177[2,1]", "correct", "nor on q_k+1"),
    ("imu.eq177[3,0]", "correct", "bias rows"),
    ("imu.eq177[3,1]", "correct", "bias rows"),
    ("imu.eq177[4,0]", "correct", "bias rows"),
    ("imu.eq177[4,1]", "correct", "bias rows"),
    ("imu.eq178[0,0]", "correct", "e_α does not depend on v_k+1"),
    ("imu.eq178[0,1]", "correct", "nor on b_ak+1"),
    ("imu.eq178[0,2]", "correct", "nor on b_gk+1"),
    ("imu.eq178[1,0]", "correct", "e_θ: only q's and b_gk (through γ̂_c)"),
    ("imu.eq178[1,1]", "correct", "the same"),
    ("imu.eq178[1,2]", "correct", "the correction uses b_gk, not b_gk+1"),
    ("imu.eq178[2,0]", "correct", "∂(R_kᵀv_k+1)/∂v_k+1 = R_kᵀ"),
    ("imu.eq178[2,1]", "correct", "e_β's α̂/β̂ correction uses b_k"),
    ("imu.eq178[2,2]", "correct", "the same"),
    ("imu.eq178[3,0]", "correct", "bias rows"),
    ("imu.eq178[3,1]", "correct", "∂e_ba/∂b_ak+1 = I"),
    ("imu.eq178[3,2]", "correct", "bias rows"),
    ("imu.eq178[4,0]", "correct", "bias rows"),
    ("imu.eq178[4,1]", "correct", "bias rows"),
    ("imu.eq178[4,2]", "correct", "∂e_bg/∂b_gk+1 = I"),
    ("imu.eq179.F", "unverifiable", "F_01, F_03, F_04, F_11, F_21, F_23, F_24 are named, never given"),
    ("imu.eq179.F_printed", "typo", "rows δb_a, δb_g print their I under δβ, δb_a instead of on the diagonal"),
    ("imu.eq179.V", "unverifiable", "two block rows of five, four block columns of six, G_ij never given"),
    ("imu.eq179.V_printed", "correct", "∂β_t+1/∂n_a = −½R δt at both ends (readings = true + noise)"),
    ("imu.eq180", "convention", "I + F_tδt is the first-order transition only for a continuous-time F_t; eq 179's F is already the transition"),
]


@pytest.fixture(scope="module")
def points():
    return notes.CONTEXT.sample(np.random.default_rng(audit.SEED), audit.SAMPLES)


@pytest.fixture(scope="module")
def findings(points):
    return {f.id: audit.audit_formula(f, notes.CONTEXT, points)[0] for f in notes.FORMULAS}


def _formula(equation: str):
    return next(f for f in notes.FORMULAS if f.equation == equation)


def _indices(finding) -> list[list[int]]:
    return [e["index"] for e in finding["entries"]]


# --- every verdict -----------------------------------------------------------------------------
@pytest.mark.parametrize("fid, verdict, why", EXPECTED, ids=[e[0] for e in EXPECTED])
def test_verdict(findings, fid, verdict, why):
    assert findings[fid]["verdict"] == verdict, f"{fid} should be {verdict}: {why}"


def test_every_formula_is_pinned_in_the_notes_order():
    assert [f.id for f in all_formulas() if f.family == "imu"] == [e[0] for e in EXPECTED]
    order = list(families())
    assert order.index("line") < order.index("imu") < order.index("quaternion")


def test_non_correct_verdicts_carry_both_kinds_of_evidence(findings):
    for fid, verdict, _ in EXPECTED:
        f = findings[fid]
        if verdict in ("typo", "inconsistent", "convention"):
            assert f["evidence"]["symbolic_zero"] is False and f["evidence"]["max_abs_diff"] > 1e-3, fid
            assert f["entries"], fid
        if verdict == "correct":
            assert f["entries"] == [] and f["evidence"]["symbolic_zero"] is True, fid


def test_unverifiable_findings_say_what_is_missing(findings):
    assert "never given" in findings["imu.eq179.F"]["explanation"]
    text = findings["imu.eq179.V"]["explanation"]
    assert "two block rows" in text and "n_ba, n_bg" in text and "G_21" in text


def test_typo_entries(findings):
    # eq 179: the four misplaced identity blocks, diagonal entries only (12 entries).
    f = findings["imu.eq179.F_printed"]
    expected = sorted([[9 + i, 6 + i] for i in range(3)] + [[9 + i, 9 + i] for i in range(3)]
                      + [[12 + i, 9 + i] for i in range(3)] + [[12 + i, 12 + i] for i in range(3)])
    assert sorted(_indices(f)) == expected
    # eq 175 (δβ, θ_k): [u]× has 6 non-zero entries, all wrong; the diagonal zeros agree.
    assert sorted(_indices(findings["imu.eq175[2,1]"])) == [[i, j] for i in range(3) for j in range(3) if i != j]
    assert len(findings["imu.eq175[1,1]"]["entries"]) == 9


def test_eq150_flags_the_rotation_and_bias_rows_only(findings):
    rows = sorted({e["index"][0] for e in findings["imu.eq150"]["entries"]})
    assert rows == [6, 7, 8, 9, 10, 11, 12, 13, 14, 15]


def test_eq154_names_both_increments(findings):
    text = findings["imu.eq154"]["explanation"]
    assert "[1, ½ω̄δt]" in text and "line 4, middle: γ̂_t ⊗ γ̂_t+1 differs" in text
    assert "line 1, α̂_t + ½(β̂_t + β̂_t+1)δt" in text


def test_eq169_and_eq177_explain_the_shape(findings):
    assert "stated R^{15×32} but is 16×32" in findings["imu.eq169"]["explanation"]
    text = findings["imu.eq177[1,1]"]["explanation"]
    assert "printed expression is 4×4, the derived 3×3" in text and "values are right" in text


# --- numeric spot checks, independent of the audit engine ---------------------------------------
def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _qconj(q):
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _qexp(v):
    th = np.linalg.norm(v)
    return np.concatenate([[np.cos(th / 2)], np.sin(th / 2) / th * v]) if th > 0 else np.array([1.0, 0, 0, 0])


def _rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _hat(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _qL(q):
    return np.stack([_qmul(q, e) for e in np.eye(4)], axis=1)


def _qR(q):
    return np.stack([_qmul(e, q) for e in np.eye(4)], axis=1)


@pytest.fixture(scope="module")
def state():
    rng = np.random.default_rng(7)
    unit = lambda: (lambda v: v / np.linalg.norm(v))(rng.normal(size=4))  # noqa: E731
    return dict(qk=unit(), qk1=unit(), gh=unit(), pk=rng.normal(size=3), pk1=rng.normal(size=3),
                vk=rng.normal(size=3), vk1=rng.normal(size=3), g=rng.normal(size=3), Dt=0.7)


def _e_theta(s, qk):
    return 2 * _qmul(_qmul(_qconj(s["gh"]), _qconj(qk)), s["qk1"])[1:]


def _e_beta(s, qk):
    return _rot(qk).T @ (s["vk1"] - s["vk"] + s["g"] * s["Dt"])


def _fd(f, s, h=1e-6):
    """Central differences of f(q_k ⊗ Exp(δ)) in δ (the kernels' local update)."""
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        cols.append((f(s, _qmul(s["qk"], _qexp(d))) - f(s, _qmul(s["qk"], _qexp(-d)))) / (2 * h))
    return np.stack(cols, axis=1)


def test_eq175_rotation_block_numerically(state):
    """FD of e_θ in δθ_k equals −br([q_k+1⁻¹ ⊗ q_k]_L[γ̂]_R), not the printed product."""
    s = state
    J = _fd(_e_theta, s)
    derived = -(_qL(_qmul(_qconj(s["qk1"]), s["qk"])) @ _qR(s["gh"]))[1:, 1:]
    assert np.allclose(J, derived, atol=1e-8)
    gamma = _qmul(_qconj(s["qk"]), s["qk1"])
    printed = (_qR(gamma) @ _qL(_qmul(_qconj(s["qk1"]), _qconj(s["qk"]))))[1:, 1:]
    assert np.max(np.abs(printed - J)) > 0.1


def test_eq175_beta_row_numerically(state):
    s = state
    J = _fd(_e_beta, s)
    Rt = _rot(s["qk"]).T
    assert np.allclose(J, _hat(Rt @ (s["vk1"] - s["vk"] + s["g"] * s["Dt"])), atol=1e-8)
    assert np.max(np.abs(J - _hat(Rt @ (s["pk1"] - s["pk"] + s["g"] * s["Dt"])))) > 0.1


def test_eq177_block_is_the_lower_right_of_the_printed_4x4(state):
    s = state

    def e_theta_j(s_, qk1):
        return 2 * _qmul(_qmul(_qconj(s_["gh"]), _qconj(s_["qk"])), qk1)[1:]

    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        cols.append((e_theta_j(s, _qmul(s["qk1"], _qexp(d))) - e_theta_j(s, _qmul(s["qk1"], _qexp(-d)))) / 2e-6)
    C = _qmul(_qmul(_qconj(s["gh"]), _qconj(s["qk"])), s["qk1"])
    assert np.allclose(np.stack(cols, axis=1), _qL(C)[1:, 1:], atol=1e-8)


def test_eq150_rotation_row_is_not_a_difference(state):
    g = state["gh"]
    assert not np.allclose(_qmul(g, g), [1, 0, 0, 0])                  # γ ⊗ γ̂ at γ = γ̂
    assert np.allclose(_qmul(_qconj(g), g), [1, 0, 0, 0])              # γ̂⁻¹ ⊗ γ at γ = γ̂


def test_eq154_increment_differs_from_exp_at_second_order():
    v = np.array([0.3, -0.2, 0.5])
    errs = [np.linalg.norm(np.concatenate([[1.0], v * s / 2]) - _qexp(v * s)) for s in (0.2, 0.1)]
    assert 3.5 < errs[0] / errs[1] < 4.5                                # O(|x|²)


def _numeric_step_inputs(rng):
    gamma = rng.normal(size=4)
    gamma /= np.linalg.norm(gamma)
    return dict(alpha=rng.normal(size=3), beta=rng.normal(size=3), gamma=gamma,
                acc_0=rng.normal(size=3), gyr_0=rng.normal(size=3), acc_1=rng.normal(size=3),
                gyr_1=rng.normal(size=3), ba=0.1 * rng.normal(size=3), bg=0.1 * rng.normal(size=3))


def _generated_step():
    """The generated NumPy kernel ImuPreintegrationStep (generated/python)."""
    import sys
    from pathlib import Path
    path = str(Path(__file__).resolve().parents[1] / "generated" / "python")
    if path not in sys.path:
        sys.path.insert(0, path)
    from slamjac_kernels import imu
    return imu.imu_preintegration_step


def _numbers(M) -> np.ndarray:
    """A matrix of numbers and series coefficients (SeriesFunction of a number) as floats."""
    return np.array(lambdify_closed_form([], list(M))(), dtype=float).reshape(M.shape)


def _notes_values(vals, dt):
    """The audit's symbols for one numeric step: R_t = R(γ), φ = ω̄δt, E = Exp(φ), J_r(φ)."""
    phi = ((vals["gyr_0"] + vals["gyr_1"]) / 2 - vals["bg"]) * dt
    sub = {}
    sub.update(zip(notes.R_t, _rot(vals["gamma"]).ravel()))
    sub.update(zip(notes.E_phi, _numbers(lie.so3_exp(sp.Matrix(phi))).ravel()))
    sub.update(zip(notes.Jr_phi, _numbers(lie.so3_right_jacobian(sp.Matrix(phi))).ravel()))
    for symbols, key in ((notes.a_t, "acc_0"), (notes.a_t1, "acc_1"), (notes.b_at, "ba"),
                         (notes.w_t, "gyr_0"), (notes.b_gt, "bg")):
        sub.update(zip(symbols, vals[key]))
    sub[notes.dt] = dt
    return sub


def _evaluate(M, sub):
    return _numbers(M.xreplace({k: sp.Float(v) for k, v in sub.items()}))


def test_audit_transition_equals_the_generated_kernels():
    """The audit's compact F, V (rotation-matrix form) equal the generated kernel's at points."""
    step = _generated_step()
    F, V = notes.discrete_transition()
    rng = np.random.default_rng(3)
    for _ in range(3):
        vals = _numeric_step_inputs(rng)
        dt = rng.uniform(0.05, 0.5)
        *_, F_kernel, V_kernel = step(**vals, dt=np.array(dt))
        sub = _notes_values(vals, dt)
        assert np.allclose(_evaluate(F, sub), F_kernel, atol=1e-10)
        assert np.allclose(_evaluate(V, sub), V_kernel, atol=1e-10)
        # the bias rows: I on the diagonal, where eq 179 prints it one block column left
        assert np.allclose(F_kernel[9:15, 9:15], np.eye(6)) and np.allclose(F_kernel[9:15, 6:9], 0)
        assert np.allclose(F_kernel[12:15, 9:12], 0)


def test_continuous_matrix_is_the_first_order_of_the_step():
    """‖F(δt) − (I + F_c δt)‖ = O(δt²) with readings constant over the step (F from the
    generated kernel, F_c derived in derive/notes/imu.py)."""
    step = _generated_step()
    rng = np.random.default_rng(5)
    vals = _numeric_step_inputs(rng)
    vals["acc_1"], vals["gyr_1"] = vals["acc_0"], vals["gyr_0"]
    Fc = notes.continuous_transition()
    errs = []
    for dt in (0.02, 0.01):
        *_, F, _ = step(**vals, dt=np.array(dt))
        errs.append(np.max(np.abs(F - (np.eye(15) + _evaluate(Fc, _notes_values(vals, dt)) * dt))))
    assert 3.5 < errs[0] / errs[1] < 4.5


# --- the engine catches what it should --------------------------------------------------------
def _replace(formula, transform):
    return dataclasses.replace(formula, notes=lambda: transform(sp.Matrix(formula.notes())))


@pytest.mark.parametrize("equation, index", [("175[0,0]", (1, 2)), ("176[0,1]", (0, 1)),
                                             ("178[2,0]", (2, 2)), ("174", (4, 0))])
def test_a_broken_transcription_is_caught(points, equation, index):
    def flip(M):
        M = sp.Matrix(M)
        M[index] = -M[index] + 1
        return M
    finding, _ = audit.audit_formula(_replace(_formula(equation), flip), notes.CONTEXT, points)
    assert finding["verdict"] == "typo" and _indices(finding) == [list(index)]


def test_correcting_the_three_misprints_of_eq175_rotation_block(points):
    """−br([γ̂]_R[q_k+1⁻¹ ⊗ q_k]_L) is right; each single fix alone leaves a typo."""
    f = _formula("175[1,1]")
    gamma_hat, q_k, q_k1 = notes.gamma_h, notes.q_k, notes.q_k1

    def block(sign, gamma, inner):
        return lambda: sign * notes._br(notes.q_right(gamma) * notes.q_left(notes._mul(notes._conj(q_k1), inner)))

    fixed = dataclasses.replace(f, notes=block(-1, gamma_hat, q_k))
    assert audit.audit_formula(fixed, notes.CONTEXT, points)[0]["verdict"] == "correct"
    for partial in (block(-1, notes.gamma_o, notes.q_wb), block(1, gamma_hat, notes.q_wb),
                    block(1, notes.gamma_o, q_k)):
        assert audit.audit_formula(dataclasses.replace(f, notes=partial), notes.CONTEXT, points)[0]["verdict"] == "typo"


def test_correcting_eq179_bias_rows_makes_it_a_first_order_convention(points):
    f = _formula("179.F_printed")

    def fixed():
        M = sp.Matrix(f.notes())
        M[9:15, 6:15] = sp.zeros(6, 9)
        M[9:15, 9:15] = sp.eye(6)
        return M
    finding, _ = audit.audit_formula(dataclasses.replace(f, notes=fixed), notes.CONTEXT, points)
    assert finding["verdict"] == "convention" and "first order in δt" in finding["explanation"]


def test_the_literal_eq175_product_cannot_be_formed():
    gamma = notes.gamma_o
    with pytest.raises(sp.ShapeError):
        notes.q_right(gamma) * notes._br(notes.q_left(notes._mul(notes._conj(notes.q_k1), notes.q_wb)))


def test_small_angle_truncation_is_the_first_order_taylor():
    x = lie.vector_symbols("x", 3)
    assert lie.truncated_in_scale(lie.quat_exp, x, 1) == sp.Matrix([1]).col_join(x / 2)
    assert notes._first_order_increment(lie.quat_exp(x)) == sp.Matrix([1]).col_join(x / 2)


# --- valid points and cost --------------------------------------------------------------------
def test_sample_points_are_valid(points):
    bound = notes.CONTEXT.bindings()
    for q in (notes.q_k, notes.q_k1, notes.gamma_h):
        fn = sp.lambdify(sorted(sp.Matrix(q).xreplace(bound).free_symbols, key=sp.default_sort_key),
                         list(sp.Matrix(q).xreplace(bound)))
        args = sorted(sp.Matrix(q).xreplace(bound).free_symbols, key=sp.default_sort_key)
        vals = np.array(fn(*[points[a] for a in args]))
        assert np.allclose(np.sum(vals**2, axis=0), 1.0)
    assert np.allclose(sum(points[s] ** 2 for s in notes.gamma_t), 1.0)
    phi = np.linalg.norm(np.stack([points[s] for s in notes.phi]), axis=0)
    assert np.all(phi >= 0.2) and np.all(points[notes.dt] > 0) and np.all(points[notes.Dt] > 0)
