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
unless a spec's comment says why not. Maps (main_role "value": projections and
unprojections, Se3Exp/Se3Log, Plücker maps, warps, rotations, preintegration steps) are
not error terms and are never linearized (check refuses them).

J is never an output. Everything — the kernel's own intermediates, J's entries, the
weighted rows and the products — is one program for the IR compiler (one CSE), so the
subexpressions J's rows share are computed once and structural zeros drop out of the
products. Nothing is expanded or simplified: the products are built over named entries.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import sympy as sp

from .kernel import LINEARIZATION_WEIGHTS as WEIGHTS
from .kernel import DerivedKernel, FrozenDict, Input, KernelSpec, SpecError

__all__ = ["WEIGHTS", "LinearizationSpec", "block_name", "block_names", "build_linearizations",
           "check", "linearization_spec", "linearize", "listing_entry"]

_SUFFIX = {"none": ("Linearization", "_linearization"),
           "scalar": ("LinearizationScalarWeight", "_linearization_scalar_weight"),
           "sqrt_info": ("LinearizationSqrtInfo", "_linearization_sqrt_info")}
RESIDUAL = "r_w"
COST = "cost"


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


def check(spec: KernelSpec) -> None:
    """SpecError unless `spec` can be linearized (the weight forms its `linearization`
    field names are checked with the spec: kernel._validate)."""
    if not spec.jacobians or spec.main_role != "residual":
        raise SpecError(f"kernel {spec.name}: only a residual kernel with Jacobians can be linearized")
    taken = {i.name for i in spec.inputs}
    for name in ("weight", "sqrt_info"):
        if name in taken:
            raise SpecError(f"kernel {spec.name}: input {name!r} clashes with the linearization's weight")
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
    J's entries, the weighted rows and the products over them."""
    spec = derived.spec
    check(spec)
    m = derived.residual.rows
    lin = linearization_spec(spec, weight, m)
    symbols = {inp.name: inp.symbols() for inp in lin.inputs}
    defs = list(derived.intermediates)
    taken = {s.name for s, _ in defs}
    e = _named("lin_e", sp.Matrix(derived.residual), defs, taken)
    J = {j.name: _named(f"lin_{j.name}_", sp.Matrix(derived.jacobians[j.name]), defs, taken)
         for j in spec.jacobians}
    n = sum(M.cols for M in J.values())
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
        # ... or √w the rows of J and e, whichever is fewer multiplications
        if m * (n + 1) < n * (n + 1) // 2 + n + 1:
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
                         group_starts=derived.group_starts, has_group_rules=False)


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


def build_linearizations(ir) -> list:
    """The IRs of the linearizations the spec of kernel IR `ir` asks for, built from the
    derivation the kernel itself was built from (ir.derived), in the order asked.

    Built with the CSE's fast mode (no SymPy pre-optimisations) and the polishing passes:
    on these sums of products it gives as few ops as the "basic" mode or fewer, in about
    half the time."""
    from .codegen import ir as ir_mod
    return [ir_mod.build(linearize(ir.derived, weight), optimizations=None, polish=True)
            for weight in ir.spec.linearization]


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
