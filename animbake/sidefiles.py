"""JSON and YAML side files (batch jobs, ``--load-camera``, ``--map``): parsed
under the same rules as the glTF reader's JSON.

* nesting at most :data:`animbake.defaults.MAX_JSON_DEPTH` levels (checked
  without recursion; a parser's own ``RecursionError`` is the same error);
* integers of at most :data:`animbake.defaults.MAX_SIDE_INT_DIGITS` digits,
  numbers within the double range, no NaN or Infinity;
* text that is UTF-8 without lone surrogates.

Every failure is an :class:`~animbake.errors.AnimbakeError` naming the file.
"""

from __future__ import annotations

import json
import math

from . import defaults
from .errors import AnimbakeError


def _int(where: str):
    def parse(s: str) -> int:
        digits = len(s.lstrip("-"))
        if digits > defaults.MAX_SIDE_INT_DIGITS:
            raise AnimbakeError(f"{where}: an integer of {digits} digits (at most "
                                f"{defaults.MAX_SIDE_INT_DIGITS})")
        return int(s)
    return parse


def _float(where: str):
    def parse(s: str) -> float:
        v = float(s)
        if not math.isfinite(v):
            raise AnimbakeError(f"{where}: the number {s[:40]} is outside the double range")
        return v
    return parse


def _constant(where: str):
    def parse(s: str):
        raise AnimbakeError(f"{where}: {s} is not a JSON number")
    return parse


def check_depth(doc, where: str, limit: int = defaults.MAX_JSON_DEPTH) -> None:
    """Refuse lists and dicts nested more than ``limit`` levels (iterative)."""
    stack = [(doc, 1)]
    while stack:
        obj, depth = stack.pop()
        if not isinstance(obj, (dict, list)):
            continue
        if depth > limit:
            raise AnimbakeError(f"{where}: nested more than {limit} levels deep")
        for v in (obj.values() if isinstance(obj, dict) else obj):
            if isinstance(v, (dict, list)):
                stack.append((v, depth + 1))


def check_text(s: str, where: str) -> None:
    """Refuse a NUL or a lone surrogate in a string from a side file."""
    if "\x00" in s:
        raise AnimbakeError(f"{where}: contains a NUL character")
    try:
        s.encode("utf-8")
    except UnicodeEncodeError as e:
        raise AnimbakeError(f"{where}: contains a lone surrogate (U+{ord(s[e.start]):04X})"
                            ) from None


def decode(raw: bytes, where: str) -> str:
    """UTF-8 text of a side file (a BOM is dropped)."""
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AnimbakeError(f"{where}: not UTF-8 text (byte {e.start})") from None
    return s[1:] if s.startswith("\ufeff") else s


def parse_json(raw: bytes | str, where: str):
    """A JSON side file's document (any JSON value), under the rules above."""
    s = decode(raw, where) if isinstance(raw, (bytes, bytearray)) else raw
    try:
        doc = json.loads(s, parse_int=_int(where), parse_float=_float(where),
                         parse_constant=_constant(where))
    except RecursionError:
        raise AnimbakeError(f"{where}: nested more than {defaults.MAX_JSON_DEPTH} levels "
                            "deep") from None
    except json.JSONDecodeError as e:
        raise AnimbakeError(f"{where}:{e.lineno}: not JSON ({e.msg})") from None
    except ValueError as e:  # int() of a huge literal, out-of-range escapes
        raise AnimbakeError(f"{where}: not JSON ({e})") from None
    check_depth(doc, where)
    return doc


def parse_yaml(text: str, where: str):
    """A YAML side file's document (``yaml.safe_load``: no tags that build
    Python objects), under the rules above."""
    try:
        import yaml  # optional (the dask extra): only YAML job files need it
    except ImportError:
        raise AnimbakeError(f"{where}: YAML files need PyYAML: pip install 'animbake[dask]' "
                            "(or PyYAML), or use JSON") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f":{mark.line + 1}" if mark is not None else ""
        raise AnimbakeError(f"{where}{at}: not valid YAML "
                            f"({getattr(e, 'problem', None) or e})") from None
    except RecursionError:
        raise AnimbakeError(f"{where}: nested more than {defaults.MAX_JSON_DEPTH} levels "
                            "deep") from None
    except (ValueError, OverflowError) as e:  # an integer of thousands of digits
        raise AnimbakeError(f"{where}: not valid YAML ({e})") from None
    check_depth(doc, where)
    _check_yaml_numbers(doc, where)
    return doc


def _check_yaml_numbers(doc, where: str) -> None:
    stack = [doc]
    while stack:
        obj = stack.pop()
        if isinstance(obj, dict):
            stack.extend(obj.keys())
            stack.extend(obj.values())
        elif isinstance(obj, list):
            stack.extend(obj)
        elif isinstance(obj, bool):
            continue
        elif isinstance(obj, int) and obj.bit_length() > defaults.MAX_SIDE_INT_DIGITS * 4:
            raise AnimbakeError(f"{where}: an integer of more than "
                                f"{defaults.MAX_SIDE_INT_DIGITS} digits")
        elif isinstance(obj, float) and not math.isfinite(obj):
            raise AnimbakeError(f"{where}: {obj} is not a finite number")
