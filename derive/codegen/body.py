"""Intermediate form → statement lines: the body of a C++ kernel (cpp_body) and of a NumPy
kernel (python_body), with the names, argument forms and types the templates need.

render.py puts these lines into the templates, which own everything around them (doc
comments, signatures, includes, layout).
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass

import sympy as sp

from ..kernel import SpecError
from ..series import FLOAT_SERIES_TOLERANCE
from .ir import ANONYMOUS_TEMPORARY, Assignment, KernelIR, Output
from .printers import CppPrinter, PythonPrinter, WIDTH, break_expression, break_lines, horner, reflow

# the math functions the C++ printer writes (std::)
_CPP_MATH = ("sqrt", "sin", "cos", "tan", "acos", "asin", "atan", "atan2", "exp", "log")


def _local_name(sym: sp.Symbol) -> str:
    # Leading underscores are for SymPy-side uniqueness; C++ reserves _X names. The CSE's
    # anonymous _t<k> print as tmp<k>; a named value (let("t_ij") is _t_ij0) keeps its name.
    if ANONYMOUS_TEMPORARY.match(sym.name):
        return f"tmp{sym.name[2:]}"
    return sym.name.lstrip("_")


def _names(ir: KernelIR, lang: str) -> dict[sp.Symbol, str]:
    names: dict[sp.Symbol, str] = {}
    kinds = {inp.name: inp.kind for inp in ir.spec.inputs}
    for sym, (inp, index) in ir.inputs.items():
        if not index:                      # scalar input: used as it is
            names[sym] = inp
        elif lang == "cpp" and kinds[inp] == "quaternion":
            # Eigen stores x, y, z, w: read through the named accessors, never coeffs().
            names[sym] = f"{inp}.{'wxyz'[index[0]]}()"
        elif lang == "cpp":
            # the input as read (cpp_argument): the argument itself, or its evaluation
            names[sym] = f"{cpp_local(inp)}({', '.join(str(i) for i in index)})"
        else:
            names[sym] = f"{inp}_{'_'.join(str(i) for i in index)}"
    for a in ir.assignments:
        names[a.target] = _local_name(a.target)
    reserved = {inp.name for inp in ir.spec.inputs} | {o.name for o in ir.outputs}
    if lang == "cpp":
        reserved |= {n for inp in ir.spec.inputs for n in (cpp_local(inp.name), cpp_template_name(inp.name))}
    locals_ = [names[a.target] for a in ir.assignments]
    if lang == "python":
        locals_ += [names[s] for s, (_, index) in ir.inputs.items() if index]
    clash = sorted((set(locals_) & reserved) | {n for n in locals_ if locals_.count(n) > 1})
    if clash:
        raise SpecError(f"kernel {ir.spec.name}: generated local names clash: {', '.join(clash)}")
    return names


@dataclass
class Body:
    lines: list[str]
    functions: list[str]       # C++ math functions used (for using-declarations)
    inputs_read: frozenset = frozenset()   # the inputs the body reads


def cpp_local(name: str) -> str:
    """The C++ body's name for an Eigen matrix or vector input `name` as it is read."""
    return f"{name}_"


def cpp_template_name(name: str) -> str:
    """The template parameter that is the C++ type of input `name`'s argument."""
    return f"{name}_Type"


def cpp_argument(name: str, kind: str, shape) -> dict:
    """How a C++ kernel takes input `name` (see templates/cpp/arguments.h.j2).

    Scalars are `const Scalar&`, not deduced (0.5 converts). A quaternion is any
    `Eigen::QuaternionBase` of Scalar (Quaternion, Map<Quaternion>); the body reads it by
    name. A matrix or vector is any `Eigen::MatrixBase` of Scalar and of the right size
    (Matrix, Map, block, column, segment, transpose, expression), read through
    `detail::ReadMatrix/ReadVector` into `cpp_local(name)`: the argument itself when its
    coefficients are in memory, else its evaluation. Keys: `template` (the type parameter,
    None for a scalar), `param` (the parameter's type), `check` and `message` (the
    static_assert, None for a scalar), `read` (the line binding the local, None when the
    body reads the parameter itself)."""
    if not shape:
        return {"template": None, "param": "const detail::NotDeduced<Scalar>&", "check": None,
                "message": None, "read": None}
    t = cpp_template_name(name)
    if kind == "quaternion":
        return {"template": t, "param": f"const Eigen::QuaternionBase<{t}>&",
                "check": f"detail::IsQuaternionInput<{t}, Scalar>::value",
                "message": f"{name}: expected an Eigen quaternion (Quaternion, Map) of the kernel's Scalar",
                "read": None}
    if len(shape) == 1:
        return {"template": t, "param": f"const Eigen::MatrixBase<{t}>&",
                "check": f"detail::IsVectorInput<{t}, Scalar, {shape[0]}>::value",
                "message": f"{name}: expected an Eigen vector of {shape[0]} entries of the kernel's Scalar",
                "read": f"const auto& {cpp_local(name)} = detail::ReadVector<{shape[0]}>({name});"}
    return {"template": t, "param": f"const Eigen::MatrixBase<{t}>&",
            "check": f"detail::IsMatrixInput<{t}, Scalar, {shape[0]}, {shape[1]}>::value",
            "message": f"{name}: expected a {shape[0]}x{shape[1]} Eigen matrix of the kernel's Scalar",
            "read": f"const auto& {cpp_local(name)} = detail::ReadMatrix<{shape[0]}, {shape[1]}>({name});"}


def _series_terms_by_scalar(fn) -> tuple[tuple, tuple]:
    """A series function's Taylor coefficients for double (and any other Scalar) and for float."""
    return fn.series_coefficients(), fn.series_coefficients(FLOAT_SERIES_TOLERANCE)


def _functions_used(ir: KernelIR) -> list[str]:
    used = set()
    exprs = [a.expr for a in ir.assignments if a.kind == "value"]
    exprs += [a.function.closed_form for a in ir.assignments if a.kind == "series"]
    exprs += [part for a in ir.assignments if a.kind == "select" for pair in a.expr.args for part in pair]
    exprs += [e for o in ir.outputs for row in o.entries for e in row]
    for e in exprs:
        e = sp.sympify(e)
        for f in e.atoms(sp.Function):
            used.add(type(f).__name__)
        if "cot" in used:                  # printed as 1/tan (printers.py)
            used = (used - {"cot"}) | {"tan"}
        for p in e.atoms(sp.Pow):
            if p.exp.is_Rational and p.exp.q == 2:
                used.add("sqrt")
    unknown = sorted(used - set(_CPP_MATH))
    if unknown:
        raise SpecError(f"kernel {ir.spec.name}: no printer for functions {', '.join(unknown)}")
    return sorted(used)


def _series_closed(a: Assignment, x: sp.Symbol):
    from ..series import _X
    return a.function.closed_form.xreplace({_X: x})


def _entries(out: Output):
    """(index text, expression) for every entry of an output, row-major."""
    for i, row in enumerate(out.entries):
        for j, e in enumerate(row):
            yield (f"{i}" if _is_vector(out) else f"{i}, {j}"), e


def _is_zero(e) -> bool:
    """A structural zero of an output (the Python template allocates such outputs zeroed)."""
    return sp.sympify(e) == 0


def _walk(items, depth, assignment, output, block):
    """Visit the IR's nested blocks in order; the callbacks emit one language's lines.
    `block(conds, depth)` returns the closing line (or None) for the block it opens."""
    for it in items:
        if isinstance(it, Assignment):
            assignment(it, depth)
        elif it[0] == "output":
            output(it[1], depth)
        else:
            _, conds, sub = it
            closing = block(conds, depth)
            _walk(sub, depth + 1, assignment, output, block)
            if closing is not None:
                closing()


def _branch_locals(ir: KernelIR) -> dict[tuple[sp.Symbol, int], list[Assignment]]:
    """For each branch of each select: the assignments that only that branch's value
    needs (directly or through each other), in program order. C++ evaluates them inside
    the branch, so the branch not taken costs nothing (Log's near-π atan2, say); NumPy
    evaluates both branches anyway. Selects and the conditions stay where they are."""
    by_target = {a.target: a for a in ir.assignments}
    leader = {a.target: a.group[0] if a.group else a.target for a in ir.assignments}
    consumers: dict[sp.Symbol, set] = {a.target: set() for a in ir.assignments}
    for a in ir.assignments:
        if a.kind == "select":
            for k, (value, cond) in enumerate(a.expr.args):
                for x in value.free_symbols & consumers.keys():
                    consumers[x].add((leader[a.target], k))
                for x in sp.sympify(cond).free_symbols & consumers.keys():
                    consumers[x].add(a.target)
        else:
            for x in a.expr.free_symbols & consumers.keys():
                consumers[x].add(a.target)
    for out in ir.outputs:
        for row in out.entries:
            for e in row:
                for x in sp.sympify(e).free_symbols & consumers.keys():
                    consumers[x].add(("output", out.name))
    position = {a.target: i for i, a in enumerate(ir.assignments)}
    local: dict[tuple[sp.Symbol, int], list[Assignment]] = {}
    taken: set = set()
    for a in ir.assignments:
        if a.kind != "select" or leader[a.target] != a.target:
            continue
        members = [by_target[t] for t in a.group] if a.group else [a]
        for k in range(len(a.expr.args)):
            # Everything this branch reaches, then drop (to a fixpoint) what is also used
            # outside it; selects are not moved (their own branches are theirs).
            reach = set()
            todo = [x for m in members for x in m.expr.args[k][0].free_symbols if x in by_target]
            while todo:
                x = todo.pop()
                if x in reach or by_target[x].kind == "select" or x in taken:
                    continue
                reach.add(x)
                todo.extend(y for y in by_target[x].expr.free_symbols if y in by_target)
            changed = True
            while changed:
                changed = False
                for x in list(reach):
                    if any(c != (a.target, k) and c not in reach for c in consumers[x]):
                        reach.discard(x)
                        changed = True
            if reach:
                local[(a.target, k)] = sorted((by_target[x] for x in reach), key=lambda b: position[b.target])
                taken |= reach
    return local


def cpp_body(ir: KernelIR) -> Body:
    names = _names(ir, "cpp")
    pr = CppPrinter(names)
    lines: list[str] = []
    branch_locals = _branch_locals(ir)
    moved = {b.target for bs in branch_locals.values() for b in bs}
    by_target = {a.target: a for a in ir.assignments}

    def assignment(it: Assignment, depth, inside_branch=False):
        if it.target in moved and not inside_branch:
            return                       # emitted inside its select's branch
        pad = "  " * depth
        target = names[it.target]
        if it.kind == "series":
            fn = it.function
            arg = pr.doprint(it.expr)
            full, short = _series_terms_by_scalar(fn)
            series = horner([sp.Rational(c) for c in full], arg, pr.number)
            closed = pr.doprint(_series_closed(it, it.expr))
            lines.append(f"{pad}// {fn.description}: Taylor series below {fn.threshold:g}, closed form above")
            lines.append(f"{pad}Scalar {target};")
            lines.append(f"{pad}if ({arg} < {pr.number(sp.Float(fn.threshold))}) {{")
            if len(short) < len(full):
                # A compile-time choice: float needs fewer terms for the same relative margin.
                lines.append(f"{pad}  // {len(short)} terms in float, {len(full)} in double (and any other Scalar)")
                lines.append(f"{pad}  {target} = std::is_same<Scalar, float>::value")
                lines.extend(break_expression(f"{pad}      ? ",
                                              horner([sp.Rational(c) for c in short], arg, pr.number),
                                              "cpp"))
                lines.extend(break_expression(f"{pad}      : ", f"{series};", "cpp"))
            else:
                lines.append(f"{pad}  {target} = {series};")
            lines.append(f"{pad}}} else {{")
            lines.append(f"{pad}  {target} = {closed};")
            lines.append(f"{pad}}}")
        elif it.kind == "select":
            if it.group and it.group[0] != it.target:
                return                   # assigned in its leader's branch
            members = [by_target[t] for t in it.group] if it.group else [it]
            for m in members:
                lines.append(f"{pad}Scalar {names[m.target]};")
            for k, (_, cond) in enumerate(it.expr.args):
                if cond is sp.true:
                    lines.append(f"{pad}}} else {{")
                else:
                    lines.append(f"{pad}{'} else if' if k else 'if'} ({pr.doprint(cond)}) {{")
                for b in branch_locals.get((it.target, k), ()):
                    assignment(b, depth + 1, inside_branch=True)
                for m in members:
                    lines.append(f"{pad}  {names[m.target]} = {pr.doprint(m.expr.args[k][0])};")
            lines.append(f"{pad}}}")
        else:
            lines.append(f"{pad}const Scalar {target} = {pr.doprint(it.expr)};")

    quaternions = {name for name, kind in ir.spec.output_kinds if kind == "quaternion"}

    def output(out: Output, depth):
        pad = "  " * depth
        ref = out.name if out.is_residual else f"(*{out.name})"
        lines.append(f"{pad}// {out.name}: {out.doc}")
        if out.name in quaternions:          # Eigen stores x, y, z, w: write by name
            for k, (_, e) in enumerate(_entries(out)):
                lines.append(f"{pad}{ref}.{'wxyz'[k]}() = {pr.doprint(e)};")
            return
        # Constant entries (structural zeros, ±1, …) first and in memory order (Eigen's
        # column-major), so that the compiler merges neighbours into wide stores; the computed
        # entries follow in row-major order as before.
        entries = list(_entries(out))
        cols = len(out.entries[0]) if out.entries else 1
        constant = [k for k, (_, e) in enumerate(entries) if sp.sympify(e).is_Number]
        computed = [k for k, (_, e) in enumerate(entries) if not sp.sympify(e).is_Number]
        for k in sorted(constant, key=lambda k: (k % cols, k // cols)) + computed:
            idx, e = entries[k]
            lines.append(f"{pad}{ref}({idx}) = {pr.doprint(e)};")

    def block(conds, depth):
        pad = "  " * depth
        lines.append(f"{pad}if ({' || '.join(f'{c} != nullptr' for c in conds)}) {{")
        return lambda: lines.append(f"{pad}}}")


    _walk(ir.blocks, 1, assignment, output, block)
    return Body(break_lines(lines, "cpp"), _functions_used(ir), _inputs_read(ir))


def _inputs_read(ir: KernelIR) -> frozenset:
    exprs = [a.expr for a in ir.assignments] + [e for o in ir.outputs for row in o.entries for e in row]
    symbols = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    return frozenset(ir.inputs[s][0] for s in symbols if s in ir.inputs)


def python_body(ir: KernelIR) -> Body:
    names = _names(ir, "python")
    pr = PythonPrinter(names)
    lines: list[str] = []
    temporaries = {names[a.target] for a in ir.assignments}
    by_target = {a.target: a for a in ir.assignments}
    statements: list[tuple[int, str, list[str]]] = []     # (last line, indent, temporaries read)

    def statement(pad: str, *texts: str):
        """Note the statement just emitted, for the dels after each temporary's last use."""
        read = set()
        for text in texts:
            read |= set(_IDENTIFIER.findall(text)) & temporaries
        statements.append((len(lines) - 1, pad, sorted(read)))
    used_inputs = sorted(
        {s for a in ir.assignments for s in a.expr.free_symbols if s in ir.inputs}
        | {s for o in ir.outputs for row in o.entries for e in row
           for s in sp.sympify(e).free_symbols if s in ir.inputs},
        key=lambda s: (list(ir.inputs).index(s)))
    for s in used_inputs:
        inp, index = ir.inputs[s]
        if not index:
            continue
        lines.append(f"    {names[s]} = {inp}[..., {', '.join(str(i) for i in index)}]")

    def assignment(it: Assignment, depth):
        pad = "    " * depth
        target = names[it.target]
        if it.kind == "series":
            fn = it.function
            arg = pr.doprint(it.expr)
            thr = pr.number(sp.Float(fn.threshold))
            series = horner([sp.Rational(c) for c in fn.series_coefficients()], arg, pr.number)
            safe = sp.Symbol(f"{target}_arg", real=True)
            names[safe] = f"{target}_arg"
            closed = pr.doprint(_series_closed(it, safe))
            # Small arguments are the common case (a rotation's angle² between nearby
            # poses), so a chunk whose points all take the series skips the closed form and
            # its transcendentals. np.where picks elementwise, so both paths give every point
            # the same bits.
            lines.append(f"{pad}# {fn.description}: Taylor series below {fn.threshold:g}, closed form above")
            lines.append(f"{pad}if np.all({arg} < {thr}):")
            lines.append(f"{pad}    {target} = {series}")
            lines.append(f"{pad}else:")
            lines.append(f"{pad}    {target}_arg = np.maximum({arg}, {thr})  # keeps the unused branch finite")
            # errstate: a point whose select takes another branch may sit at this
            # function's singularity (θ/sin θ of u at θ = π), and np.where evaluates both
            lines.append(f"{pad}    with np.errstate(divide=\"ignore\", invalid=\"ignore\"):")
            lines.append(f"{pad}        {target} = np.where({arg} < {thr}, {series}, {closed})")
            lines.append(f"{pad}    del {target}_arg")
            statement(pad, arg, closed)
        elif it.kind == "select":
            if it.group and it.group[0] != it.target:
                return                   # assigned with its leader, on the same conditions
            if it.expr.args[-1][1] is not sp.true:
                raise SpecError(f"kernel {ir.spec.name}: a branch needs an 'otherwise' case")
            members = [by_target[t] for t in it.group] if it.group else [it]
            lines.append(f"{pad}with np.errstate(divide=\"ignore\", invalid=\"ignore\"):  # both branches are evaluated")
            conds = [pr.doprint(cond) for _, cond in it.expr.args[:-1]]
            if len(members) > 1:         # a merged branch: each condition is evaluated once
                for k, cond in enumerate(conds):
                    name = f"{target}_if{k}"
                    temporaries.add(name)
                    lines.append(f"{pad}    {name} = {cond}")
                    statement(pad + "    ", cond)
                    conds[k] = name
            for m in members:
                text = None
                for k in reversed(range(len(m.expr.args))):
                    v = pr.doprint(m.expr.args[k][0])
                    text = v if text is None else f"np.where({conds[k]}, {v}, {text})"
                lines.append(f"{pad}    {names[m.target]} = {text}")
                statement(pad + "    ", text)
        else:
            text = pr.doprint(it.expr)
            lines.append(f"{pad}{target} = {text}")
            statement(pad, text)

    def output(out: Output, depth):
        # The template allocates every output for the whole batch; the body fills one chunk.
        pad = "    " * depth
        lines.append(f"{pad}# {out.name}: {out.doc}")
        if all(_is_zero(e) for _, e in _entries(out)):
            lines.append(f"{pad}pass                 # all zero (a block of structural zeros)")
        for idx, e in _entries(out):
            if _is_zero(e):
                continue                 # allocated with np.zeros (template): no strided pass
            text = pr.doprint(e)
            lines.append(_store(f"{out.name}[..., {idx}]", text, pad))
            statement(pad, text)

    def block(conds, depth):
        cond = " or ".join(f"with_{c}" for c in conds)
        line = f"{'    ' * depth}if {cond}:"
        # too long for a line: parenthesised, so that break_line breaks inside the brackets
        # (it would otherwise bracket the whole statement, `if` included: a syntax error)
        lines.append(line if len(line) <= WIDTH else f"{'    ' * depth}if ({cond}):")
        return None                      # Python closes a block by indentation


    _walk(ir.blocks, 1, assignment, output, block)
    return Body(break_lines(_free_after_last_use(lines, statements), "python"), [])


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")


def _free_after_last_use(lines: list[str], statements) -> list[str]:
    """`del` each temporary right after the statement that reads it last, so that a chunk's
    working set is its live temporaries only and their memory is reused while still in cache.
    Text order is execution order (blocks are only skipped), so nothing later reads a name
    deleted there; a name whose last reader sits in a skipped block lives to the return."""
    last = {}
    for k, (_, _, read) in enumerate(statements):
        for name in read:
            last[name] = k
    dels: dict[int, tuple[str, list[str]]] = {}
    for k, (line, pad, read) in enumerate(statements):
        dead = [name for name in read if last[name] == k]
        if dead:
            dels[line] = (pad, dead)
    out = []
    for i, line in enumerate(lines):
        out.append(line)
        if i in dels:
            pad, dead = dels[i]
            # one del per line-full of names (a del target list cannot span lines unbracketed)
            names = [dead[0]]
            for name in dead[1:]:
                if len(f"{pad}del {', '.join(names + [name])}") > WIDTH:
                    out.append(f"{pad}del {', '.join(names)}")
                    names = []
                names.append(name)
            out.append(f"{pad}del {', '.join(names)}")
    return out


_UFUNC_OPERATORS = {ast.Add: "np.add", ast.Sub: "np.subtract", ast.Mult: "np.multiply", ast.Div: "np.divide"}
_UFUNC_CALLS = {f"np.{f}" for f in PythonPrinter.NUMPY_NAMES.values()}


def _store(target: str, text: str, pad: str) -> str:
    """`target = text`, with the expression's outermost operation written straight into the
    output (NumPy's out=) when it is an arithmetic operator, a negation or a NumPy ufunc: the
    same operation on the same operands (Python evaluates a - b - c as (a - b) - c), minus one
    temporary and its copy."""
    node = ast.parse(text, mode="eval").body
    part = lambda n: ast.get_source_segment(text, n)   # noqa: E731
    if isinstance(node, ast.BinOp) and type(node.op) in _UFUNC_OPERATORS:
        return f"{pad}{_UFUNC_OPERATORS[type(node.op)]}({part(node.left)}, {part(node.right)}, out={target})"
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and not isinstance(node.operand, ast.Constant):
        return f"{pad}np.negative({part(node.operand)}, out={target})"
    if (isinstance(node, ast.Call) and part(node.func) in _UFUNC_CALLS and not node.keywords
            and not any(isinstance(a, ast.Starred) for a in node.args)):
        return f"{pad}{part(node.func)}({', '.join(part(a) for a in node.args)}, out={target})"
    return f"{pad}{target} = {text}"


def _is_vector(out: Output) -> bool:
    """Residuals and values that are columns are vectors (…, m); Jacobians stay (…, m, n)."""
    return out.role != "jacobian" and out.shape[1] == 1


def _value_shape(out: Output) -> tuple[int, ...]:
    return (out.shape[0],) if _is_vector(out) else tuple(out.shape)


def _cpp_type(shape, kind: str = "vector") -> str:
    if kind == "quaternion":
        return "Eigen::Quaternion<Scalar>"
    if len(shape) == 0:
        return "Scalar"
    if len(shape) == 1:
        return f"Eigen::Matrix<Scalar, {shape[0]}, 1>"
    return f"Eigen::Matrix<Scalar, {shape[0]}, {shape[1]}>"
