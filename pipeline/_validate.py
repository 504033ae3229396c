"""Reading and checking study files: a YAML loader and value checks that collect errors.

Private helpers of :mod:`pipeline.study`. Every check takes the list ``errs`` of problems
found so far, the key path of the value (``shapes[1].superellipse.m``) and the value; it
appends ``"<path> = <value>: <reason>"`` on failure and returns :data:`BAD`, so that one pass
over a study file reports every problem at once.
"""

from __future__ import annotations

import math
import re

import yaml

from .errors import StudyError

__all__ = ["BAD", "load_yaml", "show", "is_number", "number", "choice", "listed",
           "mapping", "field_types", "typed"]

class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-4`` as a float (YAML 1.2) and records duplicate keys."""


# PyYAML implements YAML 1.1, where ``1e-4`` (no dot) is a *string*: a classic trap for
# tolerance-like keys. This resolver adds the YAML 1.2 forms.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader, node):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, (str, int, float, bool)) and key in seen:
            loader.duplicates.append(f"{key!r} (line {key_node.start_mark.line + 1})")
        seen.add(key if isinstance(key, (str, int, float, bool)) else id(key))
    return yaml.SafeLoader.construct_mapping(loader, node, deep=True)


_Loader.add_constructor("tag:yaml.org,2002:map", _construct_mapping)


def load_yaml(text: str, source: str):
    loader = _Loader(text)
    loader.duplicates = []
    try:
        data = loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        what = " ".join(str(exc.problem or exc.context or "").split())
        raise StudyError(f"{source}: YAML syntax error at {where}{what}") from None
    except yaml.YAMLError as exc:
        raise StudyError(f"{source}: YAML error: {' '.join(str(exc).split())}") from None
    finally:
        loader.dispose()
    if loader.duplicates:
        raise StudyError(f"{source}: duplicate key {', '.join(loader.duplicates)}")
    return data


BAD = object()  # marks a value already reported


def show(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(errs, path, v, *, integer=False, gt=None, ge=None, lt=None, le=None):
    """A finite number (integral floats accepted for integers), within the given bounds."""
    if not is_number(v) or not math.isfinite(v):
        errs.append(f"{path} = {show(v)}: must be {'an integer' if integer else 'a number'}")
        return BAD
    if integer:
        if float(v) != int(v):
            errs.append(f"{path} = {show(v)}: must be an integer")
            return BAD
        v = int(v)
    else:
        v = float(v)
    for bound, ok, word in ((gt, lambda a, b: a > b, ">"), (ge, lambda a, b: a >= b, ">="),
                            (lt, lambda a, b: a < b, "<"), (le, lambda a, b: a <= b, "<=")):
        if bound is not None and not ok(v, bound):
            errs.append(f"{path} = {show(v)}: must be {word} {bound:g}")
            return BAD
    return v


def choice(errs, path, v, choices):
    if not isinstance(v, str) or v not in choices:
        errs.append(f"{path} = {show(v)}: must be one of {', '.join(choices)}")
        return BAD
    return v


def listed(errs, path, v, check):
    """A scalar or a non-empty list of distinct items, each passed through ``check``."""
    items = v if isinstance(v, list) else [v]
    if not items:
        errs.append(f"{path} = []: must not be empty")
        return BAD
    out = []
    for i, item in enumerate(items):
        p = f"{path}[{i}]" if isinstance(v, list) else path
        val = check(errs, p, item)
        if val is BAD:
            continue
        if val in out:
            errs.append(f"{p} = {show(item)}: duplicate value")
            continue
        out.append(val)
    return out if len(out) == len(items) else BAD


def mapping(errs, path, v, allowed=None):
    if v is None:
        return {}
    if not isinstance(v, dict):
        errs.append(f"{path} = {show(v)}: must be a mapping")
        return BAD
    bad = [k for k in v if not isinstance(k, str)]
    for k in bad:
        errs.append(f"{path}.{k!r}: keys must be strings")
    if allowed is not None:
        for k in v:
            if isinstance(k, str) and k not in allowed:
                hint = f"expected one of {', '.join(allowed)}" if allowed else "takes no keys"
                where = f"{path}.{k}" if path else k
                errs.append(f"{where} = {show(v[k])}: unknown key ({hint})")
    return v


def field_types(tp) -> set:
    """Python types allowed by a dataclass annotation such as ``"float | None"``."""
    text = tp if isinstance(tp, str) else getattr(tp, "__name__", str(tp))
    names = {t.strip().split("[")[0] for t in text.split("|")}
    table = {"float": float, "int": int, "str": str, "bool": bool, "None": type(None),
             "list": list, "tuple": list, "Sequence": list}
    return {table[n] for n in names if n in table} or {object}


def typed(errs, path, v, types, rules):
    """Check one option value against its annotation; returns the coerced value."""
    if v is None and type(None) in types:
        return None
    if bool in types and isinstance(v, bool):
        return v
    if list in types:
        return listed(errs, path, v, lambda e, p, x: number(e, p, x, **rules))
    if int in types and is_number(v) and float in types:
        return number(errs, path, v, **rules)
    if int in types and is_number(v):
        return number(errs, path, v, integer=True, **rules)
    if float in types and is_number(v):
        return number(errs, path, v, **rules)
    if str in types and isinstance(v, str):
        return v
    if object in types:
        return v
    names = " or ".join(sorted(t.__name__.replace("NoneType", "null") for t in types))
    errs.append(f"{path} = {show(v)}: must be of type {names}")
    return BAD
