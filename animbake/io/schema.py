"""Small typed getters for the glTF JSON, each naming where a problem is.

A hostile or broken file must end in an ``error: <what, where>`` line, never
a ``KeyError`` or ``TypeError``; every read of the JSON goes through these.
"""

from __future__ import annotations

import math

from ..errors import AnimbakeError


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(v))


def array(d: dict, key: str, where: str) -> list:
    """``d[key]`` as a list (``[]`` when absent)."""
    v = d.get(key, [])
    if not isinstance(v, list):
        raise AnimbakeError(f"{where}.{key} must be an array")
    return v


def objects(d: dict, key: str, where: str) -> list[dict]:
    """``d[key]`` as a list of objects (``[]`` when absent)."""
    v = array(d, key, where)
    for i, item in enumerate(v):
        if not isinstance(item, dict):
            raise AnimbakeError(f"{where}.{key}[{i}] must be an object")
    return v


def obj(d: dict, key: str, where: str, required: bool = False) -> dict:
    v = d.get(key)
    if v is None:
        if required:
            raise AnimbakeError(f"{where}: missing required '{key}'")
        return {}
    if not isinstance(v, dict):
        raise AnimbakeError(f"{where}.{key} must be an object")
    return v


def integer(d: dict, key: str, where: str, default=None, required: bool = False,
            minimum: int | None = None, maximum: int | None = None):
    v = d.get(key)
    if v is None:
        if required:
            raise AnimbakeError(f"{where}: missing required '{key}'")
        return default
    if not _is_int(v):
        raise AnimbakeError(f"{where}.{key} must be an integer, got {v!r:.40}")
    if minimum is not None and v < minimum:
        raise AnimbakeError(f"{where}.{key} = {v} is below the minimum {minimum}")
    if maximum is not None and v > maximum:
        raise AnimbakeError(f"{where}.{key} = {v} is above the maximum {maximum}")
    return v


def index(d: dict, key: str, n: int, where: str, what: str, required: bool = False):
    """An index into an array of length ``n`` (``what`` names that array)."""
    v = integer(d, key, where, required=required)
    if v is None:
        return None
    if not 0 <= v < n:
        raise AnimbakeError(f"{where}.{key} = {v} is out of range ({n} {what})")
    return v


def string(d: dict, key: str, where: str, default=None, required: bool = False):
    v = d.get(key)
    if v is None:
        if required:
            raise AnimbakeError(f"{where}: missing required '{key}'")
        return default
    if not isinstance(v, str):
        raise AnimbakeError(f"{where}.{key} must be a string")
    return v


def number(d: dict, key: str, where: str, default=None):
    v = d.get(key)
    if v is None:
        return default
    if not _is_num(v):
        raise AnimbakeError(f"{where}.{key} must be a finite number")
    return float(v)


def numbers(d: dict, key: str, where: str, length: int | None = None, default=None):
    """A list of finite numbers, of ``length`` when given."""
    v = d.get(key)
    if v is None:
        return default
    if not isinstance(v, list) or not all(_is_num(x) for x in v):
        raise AnimbakeError(f"{where}.{key} must be an array of finite numbers")
    if length is not None and len(v) != length:
        raise AnimbakeError(f"{where}.{key} must have {length} numbers, has {len(v)}")
    return [float(x) for x in v]


def strings(d: dict, key: str, where: str) -> list[str]:
    v = array(d, key, where)
    if not all(isinstance(x, str) for x in v):
        raise AnimbakeError(f"{where}.{key} must be an array of strings")
    return v


def indices(d: dict, key: str, n: int, where: str, what: str) -> list[int]:
    """``d[key]`` as a list of indices into an array of length ``n``."""
    v = array(d, key, where)
    for k, x in enumerate(v):
        if not (_is_int(x) and 0 <= x < n):
            raise AnimbakeError(f"{where}.{key}[{k}] = {x!r:.40} is out of range ({n} {what})")
    return v


def animation_refs_sound(an, n_accessors: int) -> bool:
    """Whether an animation's references are well-formed (channels name
    samplers in range, samplers name accessors in range), so that a writer
    can renumber them; its data may still be broken."""
    if not isinstance(an, dict):
        return False
    samplers, channels = an.get("samplers", []), an.get("channels", [])
    if not (isinstance(samplers, list) and isinstance(channels, list)):
        return False
    for smp in samplers:
        if not isinstance(smp, dict):
            return False
        for key in ("input", "output"):
            v = smp.get(key)
            if not (_is_int(v) and 0 <= v < n_accessors):
                return False
    for ch in channels:
        if not (isinstance(ch, dict) and isinstance(ch.get("target"), dict)):
            return False
        v = ch.get("sampler")
        if not (_is_int(v) and 0 <= v < len(samplers)):
            return False
    return True
