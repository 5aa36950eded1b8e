"""python/latentctl/_core.pyi held to the compiled bindings (issue 36): names, parameters and defaults.

The stub is read with `ast` and compared with the live `latentctl._core`:

- every name bound in the module (functions, classes, constants such as __version__) and in each class
  (methods, static methods, properties, __init__ and any other dunder the C++ binds) is declared in the stub,
  and every name the stub declares is bound (no stale entries); the kinds agree (a property is declared
  with @property, a static method with @staticmethod, settable properties have a setter);
- the parameters of every function agree with the signature lines pybind11 writes at the head of __doc__
  (`name(self: X, q: object, margin: bool = False) -> dict`; overloads numbered `1. name(...)`, compared with
  the stub's @overload defs in order): names in order, positional-only / keyword-only, which have a default,
  and the default's value where both sides spell it as a plain literal. Annotations are not compared.

Every mismatch is reported in one assertion message, one line each, module-qualified.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

import latentctl._core as core

STUB = Path(__file__).resolve().parents[2] / "python" / "latentctl" / "_core.pyi"

# What the test skips, and only this. Module attributes that the import system sets on every extension module
# (none of them is a binding):
MODULE_IMPLICIT = frozenset({"__name__", "__doc__", "__package__", "__loader__", "__spec__", "__file__"})
# Class attributes that py::class_ adds to every class by itself: the docstring, the owning module and
# pybind11's cross-extension conduit (recent pybind11, 3.1 here). Any other dunder in a class's __dict__ was bound on
# purpose (def("__repr__", ...), py::pickle's __getstate__/__setstate__, ...) and must be in the stub.
CLASS_IMPLICIT = frozenset({"__doc__", "__module__", "_pybind11_conduit_v1_"})
# Bases pybind11 gives every class; the stub leaves them out.
IMPLICIT_BASES = frozenset({"pybind11_object", "object"})

POSITIONAL_ONLY = "positional-only"
POSITIONAL_OR_KEYWORD = "positional-or-keyword"
KEYWORD_ONLY = "keyword-only"
VAR_POSITIONAL = "*args"
VAR_KEYWORD = "**kwargs"


class _Unparsed:
    """A default that is not a plain literal on one side (`...` in the stub, `inf` or an object's repr in
    the docstring): its presence is compared, its value is not."""

    def __repr__(self) -> str:
        return "..."


UNPARSED = _Unparsed()


@dataclass(frozen=True)
class Param:
    name: str | None  # None: pybind11's unnamed argN (positional-only; the stub may name it as it likes)
    kind: str
    has_default: bool = False
    default: object = UNPARSED

    def render(self) -> str:
        star = {VAR_POSITIONAL: "*", VAR_KEYWORD: "**"}.get(self.kind, "")
        text = star + (self.name or "_")
        return f"{text}={self.default!r}" if self.has_default else text


def render(params: list[Param]) -> str:
    out: list[str] = []
    for i, p in enumerate(params):
        if p.kind == KEYWORD_ONLY and (i == 0 or params[i - 1].kind not in (KEYWORD_ONLY, VAR_POSITIONAL)):
            out.append("*")
        out.append(p.render())
        if p.kind == POSITIONAL_ONLY and (i + 1 == len(params) or params[i + 1].kind != POSITIONAL_ONLY):
            out.append("/")
    return "(" + ", ".join(out) + ")"


# --- the bindings' side: pybind11's docstring signatures -------------------------------------------------


def _unquoted(text: str, start: int = 0):
    """(index, character, bracket depth after it) of each character of text[start:] outside quotes."""
    depth, quote = 0, None
    for i in range(start, len(text)):
        ch = text[i]
        if quote:
            if ch == quote and text[i - 1] != "\\":
                quote = None
            continue
        if ch in "'\"":
            quote = ch
            continue
        depth += (ch in "([{") - (ch in ")]}")
        yield i, ch, depth


def _split_top_level(text: str, sep: str) -> list[str]:
    """text split at `sep` outside brackets and quotes (annotations hold `[m, n]`, defaults may hold ', ')."""
    parts, start = [], 0
    for i, ch, depth in _unquoted(text):
        if ch == sep and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def _signature_body(line: str, name: str) -> str | None:
    """The text between the parentheses of `name(...) -> ret`, or None if the line is not such a signature."""
    if not line.startswith(name + "("):
        return None
    for i, ch, depth in _unquoted(line, len(name)):
        if ch in ")]}" and depth == 0:
            return line[len(name) + 1:i] if line[i + 1:].startswith(" -> ") else None
    return None


def _literal(text: str) -> object:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return UNPARSED



def _parse_doc_params(text: str) -> list[Param]:
    params: list[Param] = []
    kind = POSITIONAL_OR_KEYWORD
    for raw in _split_top_level(text, ","):
        item = raw.strip()
        if not item:
            continue
        if item == "/":  # py::pos_only()
            params = [Param(p.name, POSITIONAL_ONLY, p.has_default, p.default) for p in params]
        elif item == "*":  # py::kw_only()
            kind = KEYWORD_ONLY
        elif item.startswith("**"):
            params.append(Param(item[2:].split(":")[0].strip(), VAR_KEYWORD))
        elif item.startswith("*"):
            params.append(Param(item[1:].split(":")[0].strip(), VAR_POSITIONAL))
            kind = KEYWORD_ONLY
        else:
            head, *default = _split_top_level(item, "=")
            name = head.split(":")[0].strip()
            value = _literal(default[0].strip()) if default else UNPARSED
            if re.fullmatch(r"arg\d+", name):
                # no py::arg: pybind11 calls it argN and matches it by position only, so it and everything
                # before it (self included) cannot be passed by keyword
                params = [Param(p.name, POSITIONAL_ONLY, p.has_default, p.default) for p in params]
                params.append(Param(None, POSITIONAL_ONLY, bool(default), value))
            else:
                params.append(Param(name, kind, bool(default), value))
    return params


def doc_signatures(name: str, doc: str | None) -> list[list[Param]]:
    """The parameter lists in a pybind11 docstring: one, or one per numbered overload; [] if none is found."""
    lines = (doc or "").splitlines()
    if len(lines) > 1 and lines[1].strip() == "Overloaded function.":
        numbered = [m.group(1) for line in lines[2:] if (m := re.match(r"\d+\. (.*)$", line))]
        bodies = [_signature_body(line, name) for line in numbered]
    else:
        bodies = [_signature_body(lines[0], name)] if lines else []
    return [_parse_doc_params(b) for b in bodies if b is not None]


# --- the stub's side ----------------------------------------------------------------------------------------


def _stub_literal(node: ast.expr) -> object:
    try:
        value = ast.literal_eval(node)
    except ValueError:
        return UNPARSED
    return UNPARSED if value is Ellipsis else value


def stub_params(fn: ast.FunctionDef) -> list[Param]:
    a = fn.args
    positional = [(p, POSITIONAL_ONLY) for p in a.posonlyargs] + [(p, POSITIONAL_OR_KEYWORD) for p in a.args]
    defaults: list[ast.expr | None] = [None] * (len(positional) - len(a.defaults)) + list(a.defaults)
    params = [Param(p.arg, kind, d is not None, UNPARSED if d is None else _stub_literal(d))
              for (p, kind), d in zip(positional, defaults)]
    if a.vararg:
        params.append(Param(a.vararg.arg, VAR_POSITIONAL))
    params += [Param(p.arg, KEYWORD_ONLY, d is not None, UNPARSED if d is None else _stub_literal(d))
               for p, d in zip(a.kwonlyargs, a.kw_defaults)]
    if a.kwarg:
        params.append(Param(a.kwarg.arg, VAR_KEYWORD))
    return params


def _decorators(fn: ast.FunctionDef) -> set[str]:
    """Decorator names: `property`, `staticmethod`, `overload` (typing.overload too), `<name>.setter`."""
    names = set()
    for d in fn.decorator_list:
        if isinstance(d, ast.Name):
            names.add(d.id)
        elif isinstance(d, ast.Attribute):
            names.add(d.attr if isinstance(d.value, ast.Name) and d.value.id == "typing" else ast.unparse(d))
    return names


@dataclass
class StubEntry:
    kind: str  # "function", "method", "staticmethod", "classmethod", "property", "class", "constant", "alias"
    line: int
    overloads: list[list[Param]] | None = None  # functions: one parameter list per def (@overload: several)
    settable: bool = False  # properties: a @<name>.setter follows
    members: dict[str, StubEntry] | None = None  # classes
    bases: list[str] | None = None  # classes


def _stub_scope(body: list[ast.stmt], in_class: bool, qual: str, problems: list[str]) -> dict[str, StubEntry]:
    entries: dict[str, StubEntry] = {}
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            continue  # a stub's imports are not re-exported (PEP 484): not declarations of the module
        if isinstance(node, ast.Pass) or (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                                          and (isinstance(node.value.value, str) or node.value.value is Ellipsis)):
            continue  # docstrings (of the scope or of an attribute), `pass`, `...`
        if isinstance(node, ast.ClassDef):
            members = _stub_scope(node.body, True, f"{qual}.{node.name}", problems)
            entries[node.name] = StubEntry("class", node.lineno, members=members,
                                           bases=[ast.unparse(b) for b in node.bases])
        elif isinstance(node, ast.FunctionDef):
            decorators = _decorators(node)
            if f"{node.name}.setter" in decorators and node.name in entries:
                entries[node.name].settable = True
                continue
            if "property" in decorators:
                entries[node.name] = StubEntry("property", node.lineno)
                continue
            kind = ("staticmethod" if "staticmethod" in decorators else "classmethod" if "classmethod" in decorators
                    else "method" if in_class else "function")
            params = stub_params(node)
            if kind == "classmethod":
                params = params[1:]  # cls: bound away, as in the binding's signature
            previous = entries.get(node.name)
            if "overload" in decorators and previous is not None and previous.overloads is not None:
                previous.overloads.append(params)
            else:
                entries[node.name] = StubEntry(kind, node.lineno, overloads=[params])
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            alias = ast.unparse(node.annotation).split(".")[-1] == "TypeAlias"
            entries[node.target.id] = StubEntry("alias" if alias else "constant", node.lineno)
        elif isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            entries[node.targets[0].id] = StubEntry("alias", node.lineno)  # `X = ...` in a stub: a type alias
        else:
            problems.append(f"{qual}: stub line {node.lineno} ({type(node).__name__}) is not understood by this "
                            "test; declare names with def, class or `name: type`")
    return entries


# --- the comparison -----------------------------------------------------------------------------------------


def _live_kind(owner: object, name: str, value: object) -> str:
    if isinstance(value, property):
        return "property"
    if isinstance(value, staticmethod):
        return "staticmethod"
    if isinstance(value, classmethod):
        return "classmethod"
    if isinstance(value, type):
        return "class"
    if callable(value):
        return "method" if isinstance(owner, type) else "function"
    return "constant"


def _same_value(a: object, b: object) -> bool:
    return a == b and isinstance(a, bool) == isinstance(b, bool)


def _compare_params(qual: str, live: list[Param], stub: list[Param]) -> list[str]:
    diffs: list[str] = []
    live_names = [p.name for p in live]
    stub_names = [p.name for p in stub]
    if len(live) != len(stub) or any(a is not None and a != b for a, b in zip(live_names, stub_names)):
        missing = [n for n in live_names if n is not None and n not in stub_names]
        # with unnamed (argN) parameters in the binding, a stub name is not "extra" just for being absent there
        extra = [] if None in live_names else [n for n in stub_names if n not in live_names]
        what = [f"missing in the stub: {', '.join(missing)}" if missing else "",
                f"not in the binding: {', '.join(extra)}" if extra else ""]
        diffs.append("parameters differ (" + ("; ".join(w for w in what if w) or "order or count") + ")")
    else:
        for a, b in zip(live, stub):
            label = repr(a.name or b.name)
            if a.kind != b.kind:
                diffs.append(f"{label} is {a.kind} in the binding, {b.kind} in the stub")
            if a.has_default != b.has_default:
                diffs.append(f"{label} has a default in the binding ({a.default!r}), none in the stub" if a.has_default
                             else f"{label} has no default in the binding, the stub gives {b.default!r}")
            elif (a.has_default and a.default is not UNPARSED and b.default is not UNPARSED
                  and not _same_value(a.default, b.default)):
                diffs.append(f"{label} default: binding {a.default!r}, stub {b.default!r}")
    if diffs:
        return [f"{qual}: {'; '.join(diffs)} -- binding {render(live)}, stub {render(stub)}"]
    return []


def _compare_scope(owner: object, live: dict[str, object], stub: dict[str, StubEntry], qual: str) -> list[str]:
    problems: list[str] = []
    for name in sorted(set(live) | set(stub)):
        q = f"{qual}.{name}"
        entry = stub.get(name)
        if name not in live:
            if entry.kind == "alias" and name.startswith("_"):
                continue  # a private type alias the stub defines for itself; it claims no runtime attribute
            problems.append(f"{q}: declared in the stub (line {entry.line}) but not bound in the module")
            continue
        value = live[name]
        kind = _live_kind(owner, name, value)
        if entry is None:
            problems.append(f"{q}: bound ({kind}) but not declared in the stub")
            continue
        stub_kind = "constant" if entry.kind == "alias" else entry.kind
        if stub_kind != kind:
            problems.append(f"{q}: the binding has a {kind}, the stub (line {entry.line}) declares a {entry.kind}")
            continue
        if kind == "class":
            bases = [b.__name__ for b in value.__bases__ if b.__name__ not in IMPLICIT_BASES]
            if bases != [b.split(".")[-1] for b in entry.bases]:
                problems.append(f"{q}: bases: binding {bases}, stub {entry.bases}")
            members = {k: v for k, v in vars(value).items() if k not in CLASS_IMPLICIT}
            problems += _compare_scope(value, members, entry.members, q)
        elif kind == "property":
            if (value.fset is not None) != entry.settable:
                problems.append(f"{q}: the property is {'settable' if value.fset else 'read-only'} in the binding, "
                                f"{'settable' if entry.settable else 'read-only'} in the stub")
        elif kind != "constant":
            signatures = doc_signatures(name, getattr(owner, name).__doc__)
            if not signatures:
                problems.append(f"{q}: no pybind11 signature line at the head of its __doc__")
            elif len(signatures) != len(entry.overloads):
                problems.append(f"{q}: the binding has {len(signatures)} overload(s), the stub declares "
                                f"{len(entry.overloads)} (use typing.overload, one def per overload, in order)")
            else:
                for k, (a, b) in enumerate(zip(signatures, entry.overloads)):
                    problems += _compare_params(q if len(signatures) == 1 else f"{q} (overload {k + 1})", a, b)
    return problems


def stub_mismatches(stub_path: Path, module: object = core) -> list[str]:
    """Every disagreement between the stub at stub_path and the live module, one line each."""
    problems: list[str] = []
    qual = module.__name__
    tree = ast.parse(Path(stub_path).read_text(), filename=str(stub_path))
    stub = _stub_scope(tree.body, False, qual, problems)
    live = {k: v for k, v in vars(module).items() if k not in MODULE_IMPLICIT}
    return problems + _compare_scope(module, live, stub, qual)


# --- the tests ----------------------------------------------------------------------------------------------


def test_core_stub_matches_the_bindings():
    problems = stub_mismatches(STUB)
    assert not problems, (f"{STUB.name} disagrees with the compiled {core.__name__} ({len(problems)}):\n"
                          + "\n".join(problems))


def test_docstring_signatures_are_parsed():
    doc = ("f(*args, **kwargs)\nOverloaded function.\n\n"
           "1. f(self: m.X, a: typing.Annotated[numpy.ndarray, \"[m, n]\"], b: str = 'x, y', c: float = 0.5) -> None\n\n"
           "Some text f(not, a, signature).\n\n"
           "2. f(self: m.X, arg0: int, /, *, flag: bool = False, tail: object = inf) -> dict[str, int]\n")
    one, two = doc_signatures("f", doc)
    assert one == [Param("self", POSITIONAL_OR_KEYWORD), Param("a", POSITIONAL_OR_KEYWORD),
                   Param("b", POSITIONAL_OR_KEYWORD, True, "x, y"), Param("c", POSITIONAL_OR_KEYWORD, True, 0.5)]
    assert two == [Param("self", POSITIONAL_ONLY), Param(None, POSITIONAL_ONLY),
                   Param("flag", KEYWORD_ONLY, True, False), Param("tail", KEYWORD_ONLY, True, UNPARSED)]
    assert doc_signatures("g", "g() -> int\n\nNo parameters.\n") == [[]]
    assert doc_signatures("g", "Not a signature.") == []


def _find(body: list[ast.stmt], name: str) -> ast.stmt:
    found = [n for n in body if getattr(n, "name", None) == name
             or (isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name) and n.target.id == name)]
    assert found, f"the self-check's target {name!r} is gone from the stub: pick another"
    return found[0]


def _arg_default(fn: ast.FunctionDef, name: str) -> int:
    names = [a.arg for a in fn.args.args]
    return len(fn.args.defaults) - (len(names) - names.index(name))


def test_a_broken_stub_is_reported(tmp_path):
    """The comparison is not vacuous: each of these edits to the real stub shows up in its report."""
    tree = ast.parse(STUB.read_text())
    robot = _find(tree.body, "RobotModel")
    oracle = _find(tree.body, "StabilityOracle")
    _find(robot.body, "joint_index").name = "joint_idx"  # a renamed method
    init = _find(robot.body, "__init__")
    assert init.args.args[-1].arg == "srdf_path"
    init.args.args = init.args.args[:-1]  # srdf_path dropped
    init.args.defaults = init.args.defaults[:-1]
    oracle_init = _find(oracle.body, "__init__")
    oracle_init.args.defaults[_arg_default(oracle_init, "friction")] = ast.Constant(0.7)  # a wrong default
    check = _find(oracle.body, "check")
    assert check.args.args[4].arg == "margin" and len(check.args.defaults) == len(check.args.args) - 4
    del check.args.defaults[0]  # margin (its first defaulted parameter) loses its default
    check_batch = _find(oracle.body, "check_batch")
    check_batch.args.defaults[_arg_default(check_batch, "margin")] = ast.Constant(True)  # a changed default
    label = _find(oracle.body, "label")
    label.args.args.append(ast.arg("extra"))  # a parameter the binding does not have
    _find(robot.body, "nq").decorator_list = []  # a property declared as a method
    tree.body.remove(_find(tree.body, "VIOLATION_WEIGHT"))  # a bound constant left out
    tree.body += ast.parse("def stale_function(x: int) -> None: ...\nStaleAlias = int\n").body  # stale entries
    broken = tmp_path / "_core.pyi"
    broken.write_text(ast.unparse(tree))

    report = stub_mismatches(broken)
    text = "\n".join(report)
    expected = [
        ("latentctl._core.RobotModel.joint_index: bound", "renamed method (the old name)"),
        ("latentctl._core.RobotModel.joint_idx: declared in the stub", "renamed method (the new name)"),
        ("latentctl._core.RobotModel.__init__: parameters differ (missing in the stub: srdf_path)", "dropped"),
        ("latentctl._core.StabilityOracle.__init__: 'friction' default: binding 0.5, stub 0.7", "wrong default"),
        ("latentctl._core.StabilityOracle.check: 'margin' has a default in the binding (False), none", "lost default"),
        ("latentctl._core.StabilityOracle.check_batch: 'margin' default: binding False, stub True", "changed default"),
        ("latentctl._core.StabilityOracle.label: parameters differ (not in the binding: extra)", "added parameter"),
        ("latentctl._core.RobotModel.nq: the binding has a property, the stub (line", "property as method"),
        ("latentctl._core.VIOLATION_WEIGHT: bound (constant) but not declared", "missing constant"),
        ("latentctl._core.stale_function: declared in the stub", "stale function"),
        ("latentctl._core.StaleAlias: declared in the stub", "stale public alias"),
    ]
    missed = [what for needle, what in expected if needle not in text]
    assert not missed, f"not reported: {missed}\nreport:\n{text}"
    already = set(stub_mismatches(STUB))  # the real stub's own, if any (test_core_stub_matches_the_bindings)
    unexpected = [line for line in report if line not in already and not any(n in line for n, _ in expected)]
    assert not unexpected, "reported though not broken:\n" + "\n".join(unexpected)

