"""Fused linearization kernels: the normal-equation blocks of a kernel straight from its
derivation (issue 24).

A kernel with Jacobians J_1 … J_K (its JacobianSpecs, in order) and residual e (m rows)
that asks for it (KernelSpec.linearization, a tuple of weight forms) gets, per weight
form, a second kernel ``<Kernel>Linearization[<Form>]`` over the kernel's inputs and the
weight:

    r_w  = W·e                       the weighted residual (m)
    cost = ½‖W·e‖²                   (1)
    H_a_b = (W·J_a)ᵀ(W·J_b)          for every pair a ≤ b of Jacobians (n_a × n_b)
    g_a  = (W·J_a)ᵀ(W·e)             for every Jacobian (n_a)

The block suffixes are the Jacobian names without their "J_" (J_pose, J_point: H_pose_pose,
H_pose_point, H_point_point, g_pose, g_point). H_b_a = H_a_bᵀ is not output. Both triangles
of each diagonal block H_a_a are written, each symmetric pair computed once (the two
entries are one expression, hence one temporary): H_a_a is exactly symmetric. g is
JᵀWᵀW·e, the gradient of the cost; a Gauss-Newton step solves H·δ = −g (δ stacked in the
Jacobians' order, each applied through its Jacobian's retraction).

Weight forms (WEIGHTS):
    "none"       W = I: r_w = e.
    "scalar"     an input `weight` w ≥ 0, the IRLS weight of a robust loss: it multiplies
                 the squared error, cost = ½·w·‖e‖², H = w·JᵀJ, g = w·Jᵀe, and W = √w·I
                 (r_w = √w·e). A negative w is outside the contract: where √w multiplies
                 the rows of J and e (today's kernels), every output is NaN.
    "sqrt_info"  an input `sqrt_info`, the m×m upper-triangular square-root information
                 W (WᵀW = Σ⁻¹, e.g. the transposed Cholesky factor of Σ⁻¹); the entries
                 below its diagonal are not read.

Which kernels: every *error term* with Jacobians asks for it — a kernel whose main output
is a residual a solver minimises (KernelSpec.main_role "residual"): reprojection, relative
pose, line, photometric, IMU, camera-model reprojection and VIO errors, all three forms
unless a spec's comment says why not (ImuErrorWeighted: its weight is inside, no
"sqrt_info"). A weight form whose input would clash with one of the kernel's is refused
(check). Maps (main_role "value": projections and unprojections, Se3Exp/Se3Log, Plücker
maps, warps, rotations, preintegration steps) are not error terms and are never
linearized (check refuses them).

J is never an output. The generator builds a linearization on the kernel's compiled
program (compose): the kernel's assignments are kept as they are, e's and J's entries
become named values over them (J's structural zeros are exact zeros), and only the
weighted rows and the products — plain sums of products over those names, nothing
expanded or simplified — go through the IR compiler as a second, small program. A
product with a zero is never formed, and the op count is at most the kernel's plus the
products' over J's non-zero entries. linearize() builds the same outputs as one program
over the kernel's derivation (one CSE over everything): the symbolic reference the tests
evaluate (LinearizationSpec.residual).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import sympy as sp

from .kernel import LINEARIZATION_WEIGHTS as WEIGHTS
from .kernel import DerivedKernel, FrozenDict, Input, KernelSpec, SpecError

__all__ = ["WEIGHTS", "LinearizationSpec", "block_name", "block_names", "build_linearizations",
           "check", "compose", "linearization_spec", "linearize", "listing_entry"]

_SUFFIX = {"none": ("Linearization", "_linearization"),
           "scalar": ("LinearizationScalarWeight", "_linearization_scalar_weight"),
           "sqrt_info": ("LinearizationSqrtInfo", "_linearization_sqrt_info")}
RESIDUAL = "r_w"
COST = "cost"
# compose: a second program of more ops than this (W·J and products of a 15-row residual)
# gets only the cheap passes. Measured on ImuError's sqrt_info form (8048 ops): the
# others save 0.4% (50 ops) for 5.9 of its 7.5 CPU-s; on ImuErrorWeighted's none
# (17984 ops) 0.5% for 8.9 of 11 CPU-s. Every other second program is under 2100 ops.
LARGE_PRODUCTS = 4000
CHEAP_PASSES = ("factor_numbers", "merge_selects")


@dataclass(frozen=True)
class LinearizationSpec(KernelSpec):
    """The KernelSpec of a linearization kernel: `of` the kernel it linearizes, `weight`
    its weight form (one of WEIGHTS). Made by linearization_spec; it has no Jacobians."""

    of: KernelSpec = field(default=None, kw_only=True)
    weight: str = field(default="none", kw_only=True)


def block_name(jacobian: str) -> str:
    """The suffix a Jacobian's blocks carry: its name without a leading "J_"."""
    return jacobian[2:] if jacobian.startswith("J_") else jacobian


def block_names(spec: KernelSpec) -> tuple[list[str], list[str]]:
    """The H blocks (pairs a ≤ b in the Jacobians' order, row by row) and the g blocks."""
    names = [block_name(j.name) for j in spec.jacobians]
    H = [f"H_{a}_{b}" for i, a in enumerate(names) for b in names[i:]]
    return H, [f"g_{a}" for a in names]


def check(spec: KernelSpec, weight: str) -> None:
    """SpecError unless `spec` can be linearized with weight form `weight` (the weight
    forms its `linearization` field names are checked with the spec: kernel._validate)."""
    if not spec.jacobians or spec.main_role != "residual":
        raise SpecError(f"kernel {spec.name}: only a residual kernel with Jacobians can be linearized")
    taken = {i.name for i in spec.inputs}
    for inp in _weight_input(weight, 1):
        if inp.name in taken:
            raise SpecError(f"kernel {spec.name}: input {inp.name!r} clashes with the weight of its "
                            f"{weight!r} linearization")
    H, g = block_names(spec)
    if len(set(H + g)) != len(H) + len(g):
        raise SpecError(f"kernel {spec.name}: its Jacobian names give repeated block names")


def _weight_input(weight: str, m: int) -> tuple[Input, ...]:
    if weight == "none":
        return ()
    if weight == "scalar":
        return (Input("weight", "scalar", (), "IRLS weight w ≥ 0, multiplying the squared error "
                      "(cost = ½·w·‖e‖²)", domain="positive"),)
    return (Input("sqrt_info", "matrix", (m, m), f"upper-triangular square-root information W "
                  f"({m}×{m}, WᵀW = Σ⁻¹); the entries below the diagonal are not read"),)


def linearization_spec(spec: KernelSpec, weight: str, rows: int) -> LinearizationSpec:
    """The spec of `spec`'s linearization with weight form `weight` (`rows`: e's rows)."""
    cpp, py = _SUFFIX[weight]
    res = spec.residual_name
    docs = [(RESIDUAL, {"none": f"the residual {res}", "scalar": f"√w·{res}",
                        "sqrt_info": f"W·{res}"}[weight]),
            (COST, {"none": f"½‖{res}‖², the cost", "scalar": f"½·w·‖{res}‖², the cost",
                    "sqrt_info": f"½‖W·{res}‖², the cost"}[weight])]
    w, mid = {"none": ("", "·"), "scalar": ("w·", "·"), "sqrt_info": ("", "·WᵀW·")}[weight]
    names = [j.name for j in spec.jacobians]
    for i, a in enumerate(names):
        for b in names[i:]:
            docs.append((f"H_{block_name(a)}_{block_name(b)}", f"{w}{a}ᵀ{mid}{b}"
                         + (", symmetric, both triangles written" if a == b else "")))
    for a in names:
        docs.append((f"g_{block_name(a)}", f"{w}{a}ᵀ{mid}{res}, the cost's gradient"))
    weight_text = {"none": "W = I.",
                   "scalar": "W = √w·I: w multiplies the squared error (cost = ½·w·‖e‖², "
                             "H = w·JᵀJ, g = w·Jᵀe).",
                   "sqrt_info": "W is the upper-triangular square-root information (WᵀW = Σ⁻¹); "
                                "its entries below the diagonal are not read."}[weight]
    conventions = (
        f"Fused Gauss-Newton blocks of {spec.name} (whose conventions hold: {spec.conventions}) "
        f"with e{'' if res == 'e' else ' = ' + res} its residual and J = [{', '.join(names)}] "
        f"stacked in that order: "
        f"H_a_b = J_aᵀWᵀW·J_b for each pair a ≤ b (H_b_a = H_a_bᵀ is not output), g_a = J_aᵀWᵀW·e, "
        f"cost = ½‖W·e‖²; a Gauss-Newton step solves H·δ = −g. {weight_text} J is never formed "
        f"as an output (docs/linearization.md).")
    return LinearizationSpec(
        name=spec.name + cpp, family=spec.family, snake_name=spec.python_name + py,
        summary=f"Linearization of {spec.name}: weighted residual, cost, normal-equation blocks "
                f"H = JᵀWᵀWJ and g = JᵀWᵀW·e",
        conventions=conventions, section=spec.section, equations=spec.equations,
        inputs=tuple(spec.inputs) + _weight_input(weight, rows),
        residual=functools.partial(_evaluate, spec, weight), residual_name=RESIDUAL,
        jacobians=(), references=spec.references, preconditions=spec.preconditions,
        output_docs=tuple(docs), tangents="plain", domain=spec.domain, of=spec, weight=weight)


def _named(prefix: str, M: sp.Matrix, defs: list, taken: set) -> sp.Matrix:
    """M with each entry that is not an atom replaced by a symbol _<prefix><i>_<j> (or
    _<prefix><i> for a column), its definition appended to `defs`."""
    out = sp.zeros(M.rows, M.cols)
    for i in range(M.rows):
        for j in range(M.cols):
            e = sp.sympify(M[i, j])
            if e.is_Atom:
                out[i, j] = e
                continue
            name = f"_{prefix}{i}" if M.cols == 1 else f"_{prefix}{i}_{j}"
            if name in taken:
                raise SpecError(f"linearization: intermediate {name!r} is defined twice")
            taken.add(name)
            sym = sp.Symbol(name, real=True)
            defs.append((sym, e))
            out[i, j] = sym
    return out


def _dot(u, v):
    """Σ u_k·v_k over the non-zero products, left to right (no expansion)."""
    return sp.Add(*[a * b for a, b in zip(u, v) if a != 0 and b != 0])


def linearize(derived: DerivedKernel, weight: str) -> DerivedKernel:
    """The linearization of a derived kernel with weight form `weight` (module doc), as a
    DerivedKernel the IR compiler builds like any other: the kernel's intermediates, then
    J's entries, the weighted rows and the products over them (one program, one CSE)."""
    spec = derived.spec
    check(spec, weight)
    lin = linearization_spec(spec, weight, derived.residual.rows)
    symbols = {inp.name: inp.symbols() for inp in lin.inputs}
    return _program(lin, symbols, derived.residual, derived.jacobians, derived.intermediates,
                    derived.group_starts)


def _program(lin: LinearizationSpec, symbols: dict, residual, jacobians, intermediates=(),
             group_starts=()) -> DerivedKernel:
    """The linearization `lin` as a DerivedKernel over `symbols` (its inputs' symbol
    matrices): the definitions `intermediates`, then e's and J's non-atom entries named,
    the weighted rows and the products over the names. `residual` (m×1) and `jacobians`
    ({name: m×n}) may use the intermediates' symbols and any symbol defined elsewhere
    (compose: the kernel's compiled temporaries)."""
    spec, weight = lin.of, lin.weight
    m = residual.rows
    defs = list(intermediates)
    taken = {s.name for s, _ in defs}
    e = _named("lin_e", sp.Matrix(residual), defs, taken)
    J = {j.name: _named(f"lin_{j.name}_", sp.Matrix(jacobians[j.name]), defs, taken)
         for j in spec.jacobians}
    scale_products = None            # "scalar": w multiplies the products (H, g, cost) ...
    if weight == "none":
        WJ, We = J, e
    elif weight == "sqrt_info":
        W = symbols["sqrt_info"]
        upper = sp.Matrix(m, m, lambda i, j: W[i, j] if j >= i else 0)
        We = _named("lin_We", sp.Matrix([_dot(upper.row(k), e) for k in range(m)]), defs, taken)
        WJ = {name: _named(f"lin_W{name}_", sp.Matrix(
            m, M.cols, lambda k, c: _dot(upper.row(k), M.col(c))), defs, taken) for name, M in J.items()}
    else:
        w = symbols["weight"][0, 0]
        s = _named("lin_sqrt_w", sp.Matrix([[sp.sqrt(w)]]), defs, taken)[0, 0]
        # ... or √w the rows of J and e, whichever is fewer multiplications (over the
        # non-zero entries: √w·J_k,c for each, against w·H_r,c and w·g_r for each product
        # that is not structurally zero)
        rows = sum(1 for M in list(J.values()) + [e] for x in M if x != 0)
        names = list(J)
        meets = lambda u, v: any(x != 0 and y != 0 for x, y in zip(u, v))  # noqa: E731
        products = 1 + sum(meets(J[a].col(r), e) for a in names for r in range(J[a].cols))
        for i, a in enumerate(names):
            for b in names[i:]:
                products += sum(meets(J[a].col(r), J[b].col(c)) for r in range(J[a].cols)
                                for c in range(r if a == b else 0, J[b].cols))
        if rows < products:
            WJ = {name: _named(f"lin_W{name}_", s * M, defs, taken) for name, M in J.items()}
            We = _named("lin_We", s * e, defs, taken)
        else:
            WJ, We, scale_products = J, e, w
    values: dict[str, sp.Matrix] = {}
    r_w = We if scale_products is None else s * e

    def scaled(x):
        return x if scale_products is None or x == 0 else scale_products * x
    values[COST] = sp.Matrix([[scaled(sp.Rational(1, 2) * _dot(We, We))]])
    names = [j.name for j in spec.jacobians]
    for i, a in enumerate(names):
        for b in names[i:]:
            A, B = WJ[a], WJ[b]
            block = sp.zeros(A.cols, B.cols)
            for r in range(A.cols):
                for c in range(B.cols):
                    if a == b and c < r:
                        block[r, c] = block[c, r]      # the same expression: one temporary
                    else:
                        block[r, c] = scaled(_dot(A.col(r), B.col(c)))
            values[f"H_{block_name(a)}_{block_name(b)}"] = block
    for a in names:
        values[f"g_{block_name(a)}"] = sp.Matrix(
            [scaled(_dot(WJ[a].col(r), We)) for r in range(WJ[a].cols)])
    frozen = lambda d: FrozenDict((k, sp.ImmutableMatrix(v)) for k, v in d.items())  # noqa: E731
    return DerivedKernel(spec=lin, symbols=frozen(symbols), residual=sp.ImmutableMatrix(r_w),
                         values=frozen(values), intermediates=tuple(defs),
                         group_starts=group_starts, has_group_rules=False)


def _evaluate(spec: KernelSpec, weight: str, **inputs):
    """The linearization's outputs {r_w: …, cost: …, H_…: …, g_…: …} at `inputs` (symbol
    matrices or numbers), from the plain derivation of `spec` (LinearizationSpec.residual)."""
    from .kernel import derive
    lin = linearize(derive(spec), weight)
    table = {}
    for name, M in lin.symbols.items():
        value = sp.Matrix(inputs[name])
        for s, v in zip(M, value):
            table[s] = v
    return {name: lin.expand_intermediates(M).xreplace(table) for name, M in lin.outputs()}


def compose(ir, weight: str):
    """The linearization of compiled kernel IR `ir` with weight form `weight`, built on
    the kernel's program as it is: its assignments are kept unchanged (opaque named
    values), e's and J's entries (over their targets; J's structural zeros are exact
    zeros there) are named, and only the weighted rows and the products go through the
    IR compiler (lowering, CSE, passes) — a second program the size of the products, not
    a re-CSE of the kernel. Its op count is at most the kernel's plus the products'."""
    from .codegen.ir import cost as cost_model
    from .codegen.ir import lowering
    from .codegen.ir import passes as pass_list
    from .codegen.ir.model import ANONYMOUS_TEMPORARY, KernelIR, Output
    from .codegen.ir.schedule import build_blocks, schedule
    from .codegen.opcount import count_kernel

    spec = ir.spec
    check(spec, weight)
    # The kernel's anonymous temporaries are renamed while the second program is compiled
    # (its passes number new _t<k> after its own targets only), and restored after.
    hidden = {a.target: sp.Symbol(f"_kernel{a.target.name}", real=True) for a in ir.assignments
              if ANONYMOUS_TEMPORARY.match(a.target.name)}
    shown = {v: k for k, v in hidden.items()}
    outs = {o.name: sp.Matrix(o.entries).xreplace(hidden) for o in ir.outputs}
    residual = outs[spec.residual_name]
    lin = linearization_spec(spec, weight, residual.rows)
    symbols = dict(ir.derived.symbols)
    symbols.update({inp.name: inp.symbols() for inp in lin.inputs if inp.name not in symbols})
    program = _program(lin, symbols, residual, {j.name: outs[j.name] for j in spec.jacobians})
    base = {a.target: replace(a, needed_by=frozenset()) for a in ir.assignments}
    candidates, flat, matrices = lowering.lower(program, None)
    owners = tuple(name for name, M in matrices for _ in range(M.rows * M.cols))
    passes = None
    if cost_model.total_ops(candidates, flat) > LARGE_PRODUCTS:
        passes = [p for p in pass_list.PASSES if p.name in CHEAP_PASSES]
    candidates, flat, _ = pass_list.run(candidates, flat, passes, polish=True,
                                        ctx=pass_list.Context(None, owners))
    # the second program's anonymous temporaries are numbered after the kernel's
    start = 1 + max((int(t.name[2:]) for t in base if ANONYMOUS_TEMPORARY.match(t.name)), default=-1)
    fresh = sorted((t for t in candidates if ANONYMOUS_TEMPORARY.match(t.name)),
                   key=lambda t: int(t.name[2:]))
    rename = {t: sp.Symbol(f"_t{start + k}", real=True) for k, t in enumerate(fresh)}
    rename.update(shown)
    program_defs = {}
    for t, a in candidates.items():
        if t in shown:
            raise SpecError(f"linearization of {spec.name}: {t} is defined twice")
        a = replace(a, target=rename.get(t, t), expr=a.expr.xreplace(rename),
                    group=tuple(rename.get(g, g) for g in a.group))
        if a.target in base:
            raise SpecError(f"linearization of {spec.name}: {a.target} is defined twice")
        program_defs[a.target] = a
    flat = [sp.sympify(e).xreplace(rename) for e in flat]
    out_list, pos = [], 0
    docs = dict(lin.output_docs)
    for name, M in matrices:
        entries = [[flat[pos + i * M.cols + j] for j in range(M.cols)] for i in range(M.rows)]
        pos += M.rows * M.cols
        main = name == lin.residual_name
        out_list.append(Output(name, (M.rows, M.cols), entries, main, role="residual" if main else "value",
                               doc=docs[name]))
    everything = {**base, **program_defs}
    result = KernelIR(derived=program, inputs=lowering.input_symbols(program),
                      assignments=schedule(everything, out_list), outputs=out_list)
    result.op_count = count_kernel(result)
    result.blocks = build_blocks(result)
    return result


def build_linearizations(ir) -> list:
    """The IRs of the linearizations the spec of kernel IR `ir` asks for, in the order
    asked: each compose(ir, weight), built on the kernel's compiled program."""
    return [compose(ir, weight) for weight in ir.spec.linearization]


def listing_entry(ir) -> dict:
    """A linearization's entry under its kernel's "linearizations" in kernels.json: the
    keys of a kernel's entry that describe its call (name, header, Python function,
    inputs, outputs, op count) and its weight form."""
    from .codegen.render import kernel_context
    ctx = kernel_context(ir)
    return {"name": ctx["cpp_name"], "weight": ir.spec.weight, "cpp_header": ctx["cpp_header"],
            "python_function": ctx["python_name"],
            "inputs": [{"name": i["name"], "kind": i["kind"], "shape": i["shape"]} for i in ctx["inputs"]],
            "outputs": [{"name": o["name"], "role": o["role"], "main": o["main"], "kind": o["kind"],
                         "shape": o["shape"]} for o in ctx["outputs"]],
            "op_count": ctx["op_count"]}
