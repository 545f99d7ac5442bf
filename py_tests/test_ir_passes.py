"""The intermediate form's passes keep every value and save the ops they claim.

Each pass of derive.codegen.ir.PASSES (and the lowering's alias step) is run on a small
program written out by hand in the shape the CSE leaves (temporaries _t<k> over inputs),
then every output is expanded back to the inputs and compared with the original at random
points; the pass list's acceptance rule has its own test. The generated kernels are checked against
finite differences elsewhere (test_kernels_fd.py); these tests pin the passes down one
by one, with the saving each one exists for. The last two tests pin down what the C++
renderer does after the passes: the order of an output's stores and the local names.
"""

from __future__ import annotations

import random

import sympy as sp

from derive.codegen import ir as ir_mod
from derive.codegen.ir import Assignment, passes, products
from derive.codegen.ir.cost import total_ops
from derive.codegen.opcount import count_printed

a, b, c, d, u, x, y, z, fx, p = sp.symbols("a b c d u x y z fx p", real=True)
t0, t1, t2 = sp.symbols("_t0 _t1 _t2", real=True)


def _kernel(defs):
    return {s: Assignment(s, e) for s, e in defs}


def _expanded(e, candidates):
    """e with every temporary replaced by its definition, recursively."""
    table = {s: a.expr for s, a in candidates.items()}
    while e.free_symbols & set(table):
        e = e.xreplace(table)
    return e


def _assert_same_values(before, after):
    (cands0, outs0), (cands1, outs1) = before, after
    rng = random.Random(3)
    for _ in range(5):
        point = {s: sp.Float(rng.uniform(0.5, 2.0)) for s in (a, b, c, d, u, x, y, z, fx, p)}
        for e0, e1 in zip(outs0, outs1):
            v0 = _expanded(sp.sympify(e0), cands0).subs(point)
            v1 = _expanded(sp.sympify(e1), cands1).subs(point)
            assert abs(float(v0 - v1)) <= 1e-12 * (1 + abs(float(v0)))


def _printed(candidates, outputs):
    return (sum(count_printed(a.expr) for a in candidates.values())
            + sum(count_printed(e) for e in outputs))


def test_fold_signs_stores_a_temporary_negated_when_its_uses_become_subtractions():
    # t0 = −a·b used as c − t0·x and −t0·y: stored as a·b, the uses are c + t0·x, t0·y.
    cands = _kernel([(t0, -a * b)])
    outs = [c - t0 * x, -t0 * y]
    before = (dict(cands), list(outs))
    outs = passes.fold_signs(cands, outs)
    assert cands[t0].expr == a * b
    assert outs == [c + t0 * x, t0 * y]
    assert _printed(cands, outs) == _printed(*before) - 2
    _assert_same_values(before, (cands, outs))


def test_fold_signs_leaves_a_temporary_whose_uses_would_gain_negations():
    cands = _kernel([(t0, -a * b)])
    outs = [t0 * x, t0 * y, t0 * z]          # three products: flipping would negate each
    assert passes.fold_signs(cands, list(outs)) == outs
    assert cands[t0].expr == -a * b


def test_an_inline_product_of_the_residual_is_reused_by_a_jacobian_entry():
    # The residual p − x·t1 (t1 = fx/z) writes x·fx/z inline; the Jacobian entry
    # x·fx/z² = (x·t1)·(1/z) can reuse it — what a hand writer does with x/z.
    inv = sp.Symbol("_invz", real=True)
    cands = _kernel([(inv, 1 / z), (t1, inv * fx), (t0, inv ** 2)])
    outs = [p - x * t1, x * t0 * fx]
    before = (dict(cands), list(outs))
    total = total_ops(cands, outs)
    outs = passes.reuse_inline_products(cands, outs)
    named = [s for s in cands if s not in before[0]]
    assert len(named) == 1 and cands[named[0]].expr == x * t1
    assert outs[1] == named[0] * inv
    assert total_ops(cands, outs) == total - 2      # x·t0·fx and t0 = 1/z² gone
    _assert_same_values(before, (cands, outs))


def test_an_inline_product_used_once_stays_inline():
    inv = sp.Symbol("_invz", real=True)
    cands = _kernel([(inv, 1 / z), (t1, inv * fx)])
    outs = [p - x * t1, y * t1]              # nothing else is built from x·t1
    assert passes.reuse_inline_products(dict(cands), list(outs)) == outs


def test_a_single_use_product_gives_way_to_one_two_entries_share():
    # products.retire_single_uses: kept for PhotometricError (141 instead of 162
    # instructions per call, double, callgrind).
    # t1 = (1/f)·ray is read by J only; K writes (1/f)·s inline. Covered again without t1,
    # J = ray·((1/f)·s) and K = (1/f)·s − y share that product: one multiplication less.
    inv, ray = sp.symbols("_invf _ray", real=True)
    cands = _kernel([(inv, 1 / fx), (ray, inv * x), (t0, a + b), (t1, inv * ray)])
    outs = [p + t0 * t1, inv * t0 - y]
    before = (dict(cands), list(outs))
    total = total_ops(cands, outs)
    outs = passes.reuse_inline_products(cands, outs)
    assert all(a.expr != inv * ray for a in cands.values())     # t1 as it was is gone
    (shared,) = [s for s, a in cands.items() if a.expr == inv * t0]
    assert outs == [p + ray * shared, shared - y]
    assert total_ops(cands, outs) == total - 1
    _assert_same_values(before, (cands, outs))


def test_a_negated_temporary_covers_a_product_with_the_sign_moved_to_the_sum():
    # t0 = −a·b, t1 = t0·u; t1 − a·b·c·x is then t1 + t0·c·x: two products instead of three.
    cands = _kernel([(t0, -a * b), (t1, t0 * u)])
    outs = [t1 - a * b * c * x]
    before = (dict(cands), list(outs))
    outs = products.cover_products(cands, outs, ties=False)
    assert outs == [t1 + t0 * c * x]
    _assert_same_values(before, (cands, outs))


def test_cover_and_share_builds_entries_from_an_existing_product():
    # t1 = fx·x/z² exists; a·x·fx/z² and b·x·fx/z² + c are a·t1 and b·t1 + c.
    inv = sp.Symbol("_invz", real=True)
    cands = _kernel([(inv, 1 / z), (t0, inv * fx), (t1, t0 * inv * x)])
    outs = [t1 + c, a * x * inv ** 2 * fx, b * x * inv ** 2 * fx + c]
    before = (dict(cands), list(outs))
    outs = passes.cover_and_share(cands, outs)
    assert outs == [t1 + c, a * t1, b * t1 + c]
    assert total_ops(cands, outs) == total_ops(*before) - 6
    _assert_same_values(before, (cands, outs))


def test_factor_numbers_scales_a_sum_once():
    # 2·a·b + 2·c·x (4 ops as printed) → 2·t, t = a·b + c·x (3 + 1).
    cands: dict = {}
    outs = passes.factor_numbers(cands, [2 * a * b + 2 * c * x, -4 * a + 6 * b])
    (t,) = cands
    assert cands[t].expr == a * b + c * x
    assert outs == [2 * t, -4 * a + 6 * b]       # 2·(3b − 2a) prints no shorter: left
    _assert_same_values(({}, [2 * a * b + 2 * c * x]), (cands, outs[:1]))


def test_the_pass_driver_keeps_a_result_only_if_the_cost_falls():
    def expand(cands, outs, ctx):             # a rewrite that costs more
        return [sp.expand(e * (a + 1)) - sp.expand(e * a) for e in outs]

    def share(cands, outs, ctx):              # names a·b, read twice
        cands[t2] = Assignment(t2, a * b)
        return [e.subs(a * b, t2) for e in outs]
    cands = _kernel([])
    outs = [a * b * c + 1, a * b * x]
    plan = [ir_mod.Pass("expand", expand), ir_mod.Pass("share", share),
            ir_mod.Pass("polish", share, polish=True)]
    new_cands, new_outs, log = passes.run(cands, outs, plan, polish=False)
    assert [(r.name, r.kept) for r in log] == [("expand", False), ("share", True)]
    assert new_outs == [t2 * c + 1, t2 * x] and log[1].after[0] == log[1].before[0] - 1
    assert cands == {} and outs == [a * b * c + 1, a * b * x]     # the input is left alone
    assert [p.name for p in ir_mod.PASSES] == ["cover_and_share", "reuse_inline_products",
                                               "factor_numbers", "fold_signs", "merge_selects"]


def test_cpp_outputs_write_constant_entries_first_in_memory_order():
    # body.cpp_body: an output's constant entries (zeros, ±1) come first, in Eigen's
    # column-major memory order, so neighbouring constant stores can merge into wide ones.
    import re
    from pathlib import Path
    store = re.compile(r"^ *(\(\*\w+\)|\w+)\((\d+), (\d+)\) = (.*);$")
    constant = re.compile(r"^-?Scalar\([-0-9.e]+\)$")
    headers = sorted(Path(__file__).resolve().parents[1].glob("generated/cpp/include/slamjac/*/*.h"))
    assert headers
    blocks_with_both = 0
    for header in headers:
        lines = header.read_text().split("\n")
        k = 0
        while k < len(lines):
            m = store.match(lines[k])
            if not m:
                k += 1
                continue
            block = []
            while k < len(lines) and (s := store.match(lines[k])) and s.group(1) == m.group(1):
                block.append((int(s.group(2)), int(s.group(3)), bool(constant.match(s.group(4)))))
                k += 1
            flags = [c for _, _, c in block]
            assert flags == sorted(flags, reverse=True), f"{header.name} {m.group(1)}: constant after computed"
            consts = [(j, i) for i, j, c in block if c]
            assert consts == sorted(consts), f"{header.name} {m.group(1)}: constants not in memory order"
            blocks_with_both += any(flags) and not all(flags)
    assert blocks_with_both > 10


def test_only_anonymous_cse_temporaries_are_renamed_tmp():
    # The CSE's _t<k> print as tmp<k>; a name given with let() keeps its spelling (let("t_ij")
    # makes _t_ij0, which once printed as tmp_ij0).
    from derive.codegen.body import _local_name
    assert _local_name(sp.Symbol("_t12")) == "tmp12"
    assert _local_name(sp.Symbol("_t_ij0")) == "t_ij0"
    assert _local_name(sp.Symbol("_theta0")) == "theta0"
    assert _local_name(sp.Symbol("_neg_R_i00")) == "neg_R_i00"


# --- aliases before series lifting, merged selects ------------------------------------

def test_named_aliases_are_resolved_so_one_series_application_remains():
    # x0 := w names the value a value output returns; f(x0²) and f(w²) are then f(w²)
    # twice, and lifting sees one application (computed once) instead of two.
    from derive.lie import SinOverTheta
    from derive.series import series_functions_in
    w, x0 = sp.symbols("_w _x0", real=True)
    named = [(w, a + b), (x0, w)]
    outputs = [("r", sp.Matrix([SinOverTheta(x0 ** 2) * c, SinOverTheta(w ** 2) + x0]))]
    assert len(series_functions_in([e for _, M in outputs for e in M])) == 2
    kept, resolved = ir_mod.resolve_named_aliases(named, outputs)
    assert kept == [(w, a + b)]
    (_, M), = resolved
    assert list(M) == [SinOverTheta(w ** 2) * c, SinOverTheta(w ** 2) + w]
    assert len(series_functions_in(list(M))) == 1


def test_named_aliases_of_aliases_and_numbers_are_resolved_through():
    w, x0, x1, k = sp.symbols("_w _x0 _x1 _k", real=True)
    named = [(w, a * b), (x0, w), (x1, x0), (k, sp.Integer(2))]
    kept, resolved = ir_mod.resolve_named_aliases(named, [("r", sp.Matrix([x1 * k]))])
    assert kept == [(w, a * b)]
    assert list(resolved[0][1]) == [2 * w]


def _select(target, *pairs):
    return Assignment(target, sp.Piecewise(*pairs), kind="select")


def test_selects_on_the_same_conditions_become_one_branch():
    s1, s2, s3, s4, s5, t = sp.symbols("_p1 _p2 _p3 _p4 _p5 _t9", real=True)
    cands = _kernel([(t, s1 + c)])
    cands.update({s.target: s for s in [
        _select(s1, (a, x < 0), (b, True)),
        _select(s3, (a, y < 0), (b, True)),          # another condition
        _select(s2, (a * b, x < 0), (c, True)),
        _select(s4, (t, x < 0), (b, True)),          # reads s1 through t: not with s1
        _select(s5, (a, x < 0), (d, True)),          # needed by another output too: leads
    ]})
    outs = [s2 + s4 + s3 + t + s5, s5]
    ctx = passes.Context(owners=("r", "J"))
    before = total_ops(cands, outs)
    passes.merge_selects(cands, outs, ctx)
    # s5 is needed by both outputs, s1 and s2 (cheap) by r only: they join s5's branch.
    assert cands[s5].group == cands[s1].group == cands[s2].group == (s5, s1, s2)
    assert cands[s3].group == cands[s4].group == ()
    # The conditions are tested (and counted) once per branch: by its leader.
    from derive.codegen.opcount import count_assignment
    test = 2                                            # x < 0, and the branch on it
    assert count_assignment(cands[s5]) == 0 + test      # a or d, then the test
    assert count_assignment(cands[s1]) == 0             # a or b only
    assert count_assignment(cands[s2]) == 1             # a·b only
    assert total_ops(cands, outs) == before - 2 * test


def test_a_select_only_a_jacobian_needs_joins_the_residuals_branch_if_cheap():
    # ProjectEquidistant's shape: the residual's atan(√x)/√x and the Jacobian's slope on
    # the same test. The slope joins (one test, one jump: 245.7 → 235.7 instructions per
    # call, bench/RESULTS.md); a dear one, or one another output set needs, does not.
    s1, s2, s3, s4 = sp.symbols("_p1 _p2 _p3 _p4", real=True)
    dear = sum(sp.Symbol(f"k{i}", real=True) * a ** i for i in range(passes.HOIST_OPS))
    cands = {s.target: s for s in [
        _select(s1, (a, x < 0), (b, True)),            # r and J1
        _select(s2, ((c - s1) / x, x < 0), (d, True)),  # J1 only, reads s1: joins after it
        _select(s3, (dear, x < 0), (d, True)),         # J1 only, too dear: apart
        _select(s4, (a * c, x < 0), (b, True)),        # J2 only: not a subset of s1's
    ]}
    outs = [s1, s1 + s2 + s3, s4]
    ctx = passes.Context(owners=("r", "J1", "J2"))
    passes.merge_selects(cands, outs, ctx)
    assert cands[s1].group == cands[s2].group == (s1, s2)
    assert cands[s3].group == cands[s4].group == ()


def test_a_merged_branch_is_scheduled_in_one_place():
    # s2's value reads u, which reads s1's sibling s3 — the group {s1, s2} goes after u.
    from derive.codegen.ir.schedule import schedule
    from derive.codegen.ir import Output
    s1, s2, s3 = sp.symbols("_p1 _p2 _p3", real=True)
    cands = _kernel([(u, s3 * a)])
    cands.update({s.target: s for s in [
        _select(s1, (a, x < 0), (b, True)), _select(s2, (u, x < 0), (c, True)),
        _select(s3, (a, y < 0), (d, True))]})
    passes.merge_selects(cands, [s1 + s2])
    assert cands[s1].group == (s1, s2)
    order = [a.target for a in schedule(cands, [Output("r", (1, 1), [[s1 + s2]], True)])]
    assert order == [s3, u, s1, s2]


def test_a_select_reads_an_earlier_member_never_a_later_one():
    # In every branch the members are assigned in group order: s2 may read s1 there.
    s1, s2 = sp.symbols("_p1 _p2", real=True)
    cands = {s.target: s for s in [_select(s1, (a, x < 0), (b, True)),
                                   _select(s2, (s1, x < 0), (b, True))]}
    passes.merge_selects(cands, [s2])
    assert cands[s1].group == cands[s2].group == (s1, s2)
    # The leader (first in sort order) reading the later member: they stay apart.
    cands = {s.target: s for s in [_select(s1, (s2, x < 0), (b, True)),
                                   _select(s2, (a, x < 0), (b, True))]}
    passes.merge_selects(cands, [s1])
    assert cands[s1].group == cands[s2].group == ()

def test_exact_log_kernels_compute_each_series_coefficient_once_and_branch_once():
    # Se3Log names ξ's rotation part both ξ_w and ξ_0..2; before the aliases were
    # resolved ahead of the lifting, so3_inv_jacobian_coeff of the same θ² was computed
    # twice, and the near-π Log had one `if` per component on the same test.
    import numpy as np
    from derive import strategy
    from derive.errors import relative_pose as rp
    spec = next(s for s in rp.KERNELS if s.name == "Se3Log")
    kernel = strategy.cheapest(spec)
    rng = np.random.default_rng(5)
    w = rng.uniform(-1, 1, 3)                      # a rotation of about 1 rad, Rodrigues
    th, K = np.linalg.norm(w), np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    R = np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * K @ K
    values = {"R": R, "t": rng.uniform(-1, 1, 3)}
    env = {s: sp.Float(values[name][index]) for s, (name, index) in kernel.inputs.items()}
    seen = {}
    for a in kernel.assignments:          # evaluated in program order at one point
        if a.kind == "series":
            arg = sp.Float(sp.sympify(a.expr).xreplace(env))
            key = (a.function, round(float(arg), 12))
            assert key not in seen, f"{a.function.__name__} computed twice ({seen.get(key)}, {a.target})"
            seen[key] = a.target
            env[a.target] = sp.Float(a.function.closed_form_of(arg).evalf(30))
        else:
            env[a.target] = sp.Float(sp.sympify(a.expr).xreplace(env).evalf(30))
    assert sum(a.kind == "series" for a in kernel.assignments) == len(seen) >= 3
    conditions = [tuple(c for _, c in a.expr.args) for a in kernel.assignments
                  if a.kind == "select" and (not a.group or a.group[0] == a.target)]
    assert len(conditions) == len(set(conditions))
