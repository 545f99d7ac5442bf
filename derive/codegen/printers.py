"""Expression printers for the generated C++ and Python.

Both print integer powers as products (x*x*x, never pow) and square roots as sqrt,
and parenthesise those products so they are safe inside quotients. Symbols are
printed through a name table the template builds (inputs → element access).
"""

from __future__ import annotations

import re
import textwrap

import sympy as sp
from sympy.printing.str import StrPrinter


class _Base(StrPrinter):
    func_prefix = ""

    def __init__(self, names: dict[sp.Symbol, str]):
        super().__init__({"order": "none"})
        self.names = names

    def _print_Symbol(self, s):
        return self.names.get(s, s.name)

    def _as_ordered_terms(self, expr, order=None):
        # A sum leads with a term that prints without a minus sign, so it reads b − a, not
        # −a + b: NumPy would evaluate the latter as two array passes (negate, then add).
        terms = list(super()._as_ordered_terms(expr, order=order))
        k = next((i for i, t in enumerate(terms) if not self._print(t).startswith("-")), 0)
        return [terms[k]] + terms[:k] + terms[k + 1:]

    def _print_Pow(self, e, rational=False):
        base, exp = e.args
        b = self.parenthesize(base, 100, strict=False)
        if exp.is_Integer:
            k = int(exp)
            if k == 0:
                return self.number(1)
            prod = "*".join([b] * abs(k))
            if abs(k) > 1:
                prod = f"({prod})"
            return prod if k > 0 else f"{self.number(1)}/{prod}"
        if exp.is_Rational and exp.q == 2:
            k = int(exp.p)
            root = f"{self.func_prefix}sqrt({self._print(base)})"
            parts = [root] + [b] * ((abs(k) - 1) // 2)
            prod = "*".join(parts)
            if len(parts) > 1:
                prod = f"({prod})"
            return prod if k > 0 else f"{self.number(1)}/{prod}"
        raise ValueError(f"printer: non-integer, non-half power {e} is not supported")

    def _print_Function(self, e):
        name = type(e).__name__
        return f"{self.func_prefix}{name}({', '.join(self._print(a) for a in e.args)})"

    def _print_cot(self, e):
        # Neither C++ nor NumPy has cot; 1/tan is finite wherever cot is (and ±inf at 0).
        return f"({self.number(1)}/{self.func_prefix}tan({self._print(e.args[0])}))"

    def _print_Rational(self, e):
        return self.number(e)

    def _print_Integer(self, e):
        return self.number(e)

    def _print_Float(self, e):
        return self.number(e)

    def _print_Half(self, e):
        return self.number(e)

    def _print_One(self, e):
        return self.number(e)

    def _print_NegativeOne(self, e):
        return "-" + self.number(1)

    def _print_Zero(self, e):
        return self.number(0)

    def number(self, value) -> str:
        raise NotImplementedError


class CppPrinter(_Base):
    """Scalar-templated C++: literals as Scalar(...), unqualified math (std:: brought in
    with using-declarations so argument-dependent lookup also finds e.g. Jet overloads)."""

    def _print_And(self, e):
        return " && ".join(f"({self._print(a)})" for a in e.args)

    def number(self, value) -> str:
        value = sp.sympify(value)
        if value.is_Integer:
            return f"Scalar({int(value)})"
        return f"Scalar({float(value)!r})"


class PythonPrinter(_Base):
    """NumPy: functions as np.*; Python float literals (weakly typed, so float32
    inputs stay float32 under NumPy's promotion rules).

    Every function prints under the name it has in each NumPy that pyproject.toml admits
    (numpy>=1.24): arccos, not NumPy 2's alias acos. A function outside NUMPY_NAMES is an
    error, not a guess."""

    func_prefix = "np."
    # SymPy function → NumPy ufunc, each present in NumPy 1.24 (the inverse trigonometric
    # ones under their arc* names: NumPy 2.0 added the acos/atan2/… aliases)
    NUMPY_NAMES = {"sqrt": "sqrt", "sin": "sin", "cos": "cos", "tan": "tan",
                   "asin": "arcsin", "acos": "arccos", "atan": "arctan", "atan2": "arctan2",
                   "exp": "exp", "log": "log"}

    def _print_Function(self, e):
        name = type(e).__name__
        if name not in self.NUMPY_NAMES:
            raise ValueError(f"printer: function {name} has no NumPy counterpart here "
                             f"(known: {', '.join(sorted(self.NUMPY_NAMES))})")
        return f"np.{self.NUMPY_NAMES[name]}({', '.join(self._print(a) for a in e.args)})"

    def _print_And(self, e):
        # elementwise over a batch (Python's `and` is not); & binds tighter than >=
        return " & ".join(f"({self._print(a)})" for a in e.args)

    def number(self, value) -> str:
        value = sp.sympify(value)
        if value.is_Integer:
            return f"{int(value)}.0"
        return repr(float(value))


def horner(coeffs, x: str, number) -> str:
    """c0 + x*(c1 + x*(c2 + …)) as text."""
    text = number(coeffs[-1])
    for c in reversed(coeffs[:-1]):
        text = f"{number(c)} + {x}*({text})"
    return text


# ---------------------------------------------------------------------------------------
# Line layout: one printed statement → lines of at most WIDTH columns.
#
# The breaker works on the printed text's tokens and only ever replaces the whitespace
# between two tokens by a line break and indentation (Python: and may put parentheses
# around a whole right-hand side), so the code it lays out is the same code: the same
# tokens, hence the same operations in the same order.

WIDTH = 100

_TOKEN = re.compile(r"""
    (?P<string>"(?:[^"\\]|\\.)*"|'(?:[^'\\]|\\.)*')
  | (?P<number>\d+(?:\.\d*)?(?:[eE][+-]?\d+)?)
  | (?P<name>\.\.\.|[A-Za-z_][A-Za-z_0-9]*(?:(?:\.|::)[A-Za-z_][A-Za-z_0-9]*)*)
  | (?P<op>&&|\|\||==|!=|<=|>=|<<|>>|\*\*|//|[-+*/%<>=!&|^~?:,;.{}])
  | (?P<open>[(\[])
  | (?P<close>[)\]])
""", re.VERBOSE)

# Break points, loosest first: a sequence breaks at the loosest operator it holds at its
# top level (outside brackets). A comma ends its line; any other operator starts the next.
_LEVELS = ((",",), ("||", "or"), ("&&", "and"), ("|",), ("&",),
           ("<", ">", "<=", ">=", "==", "!="), ("+", "-"), ("*", "/", "%"))
_LEVEL = {op: k for k, ops in enumerate(_LEVELS) for op in ops}
_WORD_OPERATORS = {"or", "and"}
_HANG = 8          # continuation indent (from the statement's) when aligning would not fit
_MIN_ROOM = 30     # an aligned continuation leaves at least this many columns
_FILL_DEPTH = 4    # a chain of brackets nested this deep at its end is filled, not aligned


class _Tok:
    __slots__ = ("text", "space", "kind")

    def __init__(self, text, space, kind):
        self.text, self.space, self.kind = text, space, kind


class _Group:
    __slots__ = ("open", "items", "close", "space")

    def __init__(self, open_, items, close):
        self.open, self.items, self.close, self.space = open_, items, close, open_.space


def _tokens(text: str) -> list[_Tok]:
    out, pos = [], 0
    while pos < len(text):
        stripped = len(text) - len(text[pos:].lstrip())
        space, pos = text[pos:stripped], stripped
        if pos == len(text):
            break
        m = _TOKEN.match(text, pos)
        if m is None:                      # anything else stays one token of its own
            out.append(_Tok(text[pos], space, "op"))
            pos += 1
            continue
        out.append(_Tok(m.group(), space, m.lastgroup))
        pos = m.end()
    return out


def _tree(tokens: list[_Tok]) -> list:
    """Tokens → items, each a token or a bracketed _Group of items (unbalanced brackets
    stay tokens)."""
    stack: list[list] = [[]]
    opens: list[_Tok] = []
    for t in tokens:
        if t.kind == "open":
            opens.append(t)
            stack.append([])
        elif t.kind == "close" and opens and "([".index(opens[-1].text) == ")]".index(t.text):
            items = stack.pop()
            stack[-1].append(_Group(opens.pop(), items, t))
        else:
            stack[-1].append(t)
    while opens:                           # unbalanced: flatten back
        items = stack.pop()
        stack[-1].extend([opens.pop()] + items)
    return stack[0]


def _flat(items, first=True) -> str:
    parts = []
    for k, it in enumerate(items):
        space = "" if (k == 0 and first) else it.space
        if isinstance(it, _Group):
            parts.append(f"{space}{it.open.text}{_flat(it.items)}{it.close.text}")
        else:
            parts.append(f"{space}{it.text}")
    return "".join(parts)


def _is_operand_end(it) -> bool:
    """Whether an operator after `it` is binary (else it is unary: -x, *args)."""
    if isinstance(it, _Group):
        return True
    return it.kind in ("name", "number", "string") and it.text not in _WORD_OPERATORS


def _split(items):
    """[(operator token or None, operand items)] at the loosest binary operator on the
    top level of `items`, or None when there is none."""
    binary = []
    for k, it in enumerate(items):
        if isinstance(it, _Tok) and it.text in _LEVEL and k > 0 and _is_operand_end(items[k - 1]):
            binary.append((k, _LEVEL[it.text]))
    if not binary:
        return None
    level = min(lv for _, lv in binary)
    cuts = [k for k, lv in binary if lv == level]
    pieces, start, op = [], 0, None
    for k in cuts:
        pieces.append((op, items[start:k]))
        op, start = items[k], k + 1
    pieces.append((op, items[start:]))
    return pieces


def _atoms(items, first=True):
    """items flattened to [(space before, text, break rank)]: a line may break before a
    binary operator (rank 2 when written with a space before it, else 1) and after a
    comma (rank 2); rank 0 is no break point."""
    out = []
    for k, it in enumerate(items):
        space = "" if (k == 0 and first) else it.space
        if isinstance(it, _Group):
            out.append((space, it.open.text, 0))
            out.extend(_atoms(it.items))
            out.append(("", it.close.text, 0))
            continue
        rank = 0
        if it.text in _LEVEL and it.text != "," and k > 0 and _is_operand_end(items[k - 1]):
            rank = 2 if space else 1
        elif k > 0 and isinstance(items[k - 1], _Tok) and items[k - 1].text == "," and space:
            rank = 2
        out.append((space, it.text, rank))
    return out


def _fill(items, col: int, trail: int, indent: int) -> list[tuple[int, str]]:
    """Items filled line by line like a paragraph, continuation lines at the statement's
    indentation + _HANG: for a right-nested chain (a Horner polynomial) or text already too
    far right, where aligning each level under its bracket would run off the margin.
    Breaks where the text has a space (before an operator, after a comma); a piece still
    too long also breaks before its unspaced operators. Only used inside brackets."""
    hang = col + 4 if col + 4 <= WIDTH - 2 * _MIN_ROOM else indent + _HANG

    def runs(atoms, at):                   # atoms cut before each break of rank >= at
        cut: list[list] = []
        for atom in atoms:
            if atom[2] >= at or not cut:
                cut.append([])
            cut[-1].append(atom)
        return cut

    def joined(run):
        return run[0][1] + "".join(space + text for space, text, _ in run[1:])

    out = [(col, "")]
    chain = runs(_atoms(items), 2)
    for k, run in enumerate(chain):
        tail = trail if k == len(chain) - 1 else 0
        c, t = out[-1]
        space, text = ("" if not t else run[0][0]), joined(run)
        if c + len(t) + len(space) + len(text) + tail <= WIDTH:
            out[-1] = (c, t + space + text)
            continue
        if hang + len(text) + tail <= WIDTH:
            out.append((hang, text))
            continue
        subs = runs(run, 1)                # too long for any line: break it further
        for m, sub in enumerate(subs):
            c, t = out[-1]
            space, text = ("" if not t else sub[0][0]), joined(sub)
            if c + len(t) + len(space) + len(text) + (tail if m == len(subs) - 1 else 0) <= WIDTH:
                out[-1] = (c, t + space + text)
            else:
                out.append((hang, text))
    return out


def _tail_depth(items) -> int:
    """How deep parenthesised subexpressions (not call arguments) nest at the end of
    items: c0 + x*(c1 + x*(c2)) is 2."""
    if len(items) > 1 and isinstance(items[-1], _Group) and not _is_operand_end(items[-2]):
        return 1 + _tail_depth(items[-1].items)
    return 0


def _lay(items, col: int, trail: int, indent: int, bracketed: bool) -> list[tuple[int, str]]:
    """`items` laid out from column `col` with `trail` columns of text to follow on the
    last line: [(column, text)] per line, the first at `col` (its text may be empty when
    the layout starts on the next line). `indent` is the statement's indentation;
    `bracketed` says a line break here is inside brackets (always so in C++; in Python
    the top level of a statement is not, and a break there adds parentheses)."""
    text = _flat(items)
    if col + len(text) + trail <= WIDTH:
        return [(col, text)]
    pieces = _split(items)
    if pieces is not None and not bracketed:
        inner = _lay(items, col + 1, trail + 1, indent, True)
        (c0, t0), (cn, tn) = inner[0], inner[-1]
        inner[0] = (col, "(" + t0)
        inner[-1] = (cn, tn + ")") if len(inner) > 1 else (col, "(" + t0 + ")")
        return inner
    if _tail_depth(items) >= _FILL_DEPTH or col > WIDTH - _MIN_ROOM:
        return _fill(items, col, trail, indent)
    if pieces is not None:
        out = _lay_pieces(pieces, col, trail, indent)
        if _overflows(out, trail):
            # a piece with nothing to break at runs past the margin when aligned under
            # its bracket (a keyword argument of a long signature): hang it instead
            filled = _fill(items, col, trail, indent)
            if not _overflows(filled, trail):
                return filled
        return out
    return _lay_operand(items, col, trail, indent)


def _overflows(lines: list[tuple[int, str]], trail: int) -> bool:
    """Whether a layout (_lay's [(column, text)]) runs past WIDTH, counting the `trail`
    columns that follow its last line."""
    last = len(lines) - 1
    return any(c + len(t) + (trail if k == last else 0) > WIDTH for k, (c, t) in enumerate(lines))


def _lay_pieces(pieces, col, trail, indent) -> list[tuple[int, str]]:
    out: list[tuple[int, str]] = []
    last = len(pieces) - 1
    multi = False                          # the current line ends a multi-line operand
    for k, (op, operand) in enumerate(pieces):
        tail = trail if k == last else (1 if pieces[k + 1][0].text == "," else 0)
        if op is None:
            sub = _lay(operand, col, tail, indent, True)
            out.extend(sub)
            multi = len(sub) > 1
            continue
        body = _flat(operand)
        space = operand[0].space if operand else ""
        if op.text == ",":
            lead, joined = "", f",{space}{body}"
        else:
            lead = f"{op.text}{space}"
            joined = f"{op.space}{lead}{body}"
        c, t = out[-1]
        end = c + len(t)
        if not multi and end + len(joined) + tail <= WIDTH:
            out[-1] = (c, t + joined)
            continue
        if op.text == ",":
            out[-1] = (c, t + ",")
            end += 1
        if col + len(lead) + len(body) + tail <= WIDTH:
            out.append((col, lead + body))
            multi = False
            continue
        here = end + len(joined) - len(body)
        if op.text != "," and not multi and here <= WIDTH - _MIN_ROOM:
            # room left on this line: the operand starts here and breaks inside
            sub = _lay(operand, here, tail, indent, True)
            out[-1] = (c, t + joined[:len(joined) - len(body)] + sub[0][1])
        else:
            sub = _lay(operand, col + len(lead), tail, indent, True)
            out.append((col, lead + sub[0][1]))
        out.extend(sub[1:])
        multi = len(sub) > 1
    return out


def _lay_operand(items, col, trail, indent) -> list[tuple[int, str]]:
    """One operand (no binary operator on its top level): break inside its longest
    bracketed group, aligned after the opening bracket (or hanging when that is too far
    right)."""
    groups = [k for k, it in enumerate(items) if isinstance(it, _Group) and it.items]
    if not groups:
        return [(col, _flat(items))]       # nothing to break at: left as it is
    g = max(groups, key=lambda k: len(_flat(items[k].items)))
    group = items[g]
    prefix = (_flat(items[:g]) + group.space if g else "") + group.open.text
    after = group.close.text + _flat(items[g + 1:], first=False)
    inner = _lay(group.items, col + len(prefix), len(after) + trail, indent, True)
    out = [(col, prefix + inner[0][1])] + inner[1:]
    c, t = out[-1]
    out[-1] = (c, t + after)
    return out


# code, then an end-of-line comment: a # outside string literals
_TRAILING_COMMENT = re.compile(r"""^(?P<code>(?:[^#"']|"[^"]*"|'[^']*')*?)\s+#\s?(?P<text>.*)$""")


def break_line(line: str, lang: str) -> list[str]:
    """One line of generated code as lines of at most WIDTH columns, the same code.

    A statement breaks at the loosest operator on the top level of its right-hand side
    (C++ and Python alike: a comma ends its line, any other operator starts the next,
    aligned under the first operand); an operand that is still too long breaks inside
    its longest bracketed group. Python breaks only inside brackets: a right-hand side
    broken at its top level gets parentheses. A comment wraps at word boundaries; a
    Python end-of-line comment moves to its own line above. What has no break point (a
    long name or string) is left as it is."""
    if len(line) <= WIDTH:
        return [line]
    indent = len(line) - len(line.lstrip(" "))
    pad, body = line[:indent], line[indent:]
    marker = "//" if lang == "cpp" else "#"
    if body.startswith(marker):
        return reflow(line, marker=marker)
    if lang == "python":
        m = _TRAILING_COMMENT.match(body)
        if m:
            return (break_line(f"{pad}# {m.group('text')}", lang)
                    + break_line(pad + m.group("code").rstrip(), lang))
    items = _tree(_tokens(body))
    k = next((k for k, it in enumerate(items) if isinstance(it, _Tok) and it.text == "="), None)
    head = "" if k is None else _flat(items[:k + 1]) + " "
    return break_expression(pad + head, _flat(items if k is None else items[k + 1:]), lang)


def break_expression(head: str, text: str, lang: str) -> list[str]:
    """`head` (kept as it is) followed by the code `text`, laid out as break_line does;
    a `;`, `:` or `{` ending `text` stays at the end of the last line."""
    indent = len(head) - len(head.lstrip(" "))
    expr = _tree(_tokens(text))
    n = len(expr)
    while n > 1 and isinstance(expr[n - 1], _Tok) and expr[n - 1].text in (";", ":", "{"):
        n -= 1
    expr, tail = expr[:n], _flat(expr[n:], first=False)
    if not expr:
        return [head + text]
    out = _lay(expr, len(head), len(tail), indent, lang == "cpp")
    lines = [head + out[0][1]] + [" " * c + t for c, t in out[1:]]
    lines[-1] += tail
    return [ln.rstrip() for ln in lines]


def reflow(line: str, extra: int = 2, marker: str = "") -> list[str]:
    """A line of prose (a comment, a docstring line) wrapped at word boundaries to WIDTH
    columns: continuation lines repeat its indentation (and comment `marker`, when it
    starts with it) and indent `extra` more. A word longer than a line stays whole."""
    if len(line) <= WIDTH:
        return [line]
    indent = len(line) - len(line.lstrip(" "))
    body = line[indent:]
    lead = " " * indent
    if marker and body.startswith(marker):
        rest = body[len(marker):]
        inner = len(rest) - len(rest.lstrip(" "))
        lead, body = lead + marker + rest[:inner], rest[inner:]
    return textwrap.wrap(body, width=WIDTH, initial_indent=lead,
                         subsequent_indent=lead + " " * extra, break_on_hyphens=False,
                         break_long_words=False)


def break_lines(lines, lang: str) -> list[str]:
    """break_line over lines (each one statement or comment)."""
    return [piece for line in lines for piece in break_line(line, lang)]
