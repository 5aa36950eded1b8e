"""Type checks of the configuration dataclasses' fields against their annotations: a config file, a damaged
``dataset.json`` or a hostile ``run.json`` can hold any JSON value, and a wrong one should be a named
ValueError, not a TypeError deep inside (or an allocation of terabytes)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

_SCALARS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "float": (lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v), "a finite number"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "None": (lambda v: v is None, "null"),
}


def _matches(value: Any, annotation: str) -> tuple[bool, str]:
    """Whether `value` has the type that `annotation` (a string, as `from __future__ import annotations`
    leaves it) names, and that type in words."""
    results = []
    for alt in (a.strip() for a in annotation.split("|")):
        if alt.startswith("tuple[") and alt.endswith("]"):
            items = [i.strip() for i in alt[6:-1].split(",")]
            variadic = items[-1] == "..."
            check, item_words = _SCALARS[items[0]]
            ok = isinstance(value, tuple) and all(check(v) for v in value)
            ok = ok and (variadic or len(value) == len(items))
            results.append((ok, f"a list of {item_words.split(' ', 1)[1]}s" + ("" if variadic else f" of length {len(items)}")))
        else:
            check, words = _SCALARS[alt]
            results.append((check(value), words))
    return any(ok for ok, _ in results), " or ".join(w for _, w in results)


def check_field_types(config: Any, what: str) -> None:
    """Raise ValueError naming the first field of the dataclass `config` whose value does not have its
    annotated type: "`what` FIELD must be TYPE, got VALUE"."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        ok, words = _matches(value, str(f.type))
        if not ok:
            raise ValueError(f"{what} {f.name} must be {words}, got {value!r}")
