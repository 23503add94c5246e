"""How many bytes a glTF animation's samplers take in the file (accessor tables).

Input -> output example::

    doc (the parsed glTF JSON), animation 0, samplers [0, 1]
    -> 1848: the input and output accessors those samplers use (each once),
       count x component size x components
"""

from __future__ import annotations

#: componentType -> bytes (glTF 2.0 3.6.2.2, accessor data types)
_COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
#: accessor type -> components (glTF 2.0 3.6.2.3)
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def sampler_bytes(doc: dict, animation: int, samplers) -> int | None:
    """Bytes of the accessors that the samplers ``samplers`` (indices) of
    animation ``animation`` read, each accessor counted once; None where the
    tables do not hold them (the reader has refused or skipped such input)."""
    try:
        table = doc["animations"][animation].get("samplers", [])
        accs = doc.get("accessors", [])
        used = set()
        for s in samplers:
            used.update((table[s]["input"], table[s]["output"]))
        return int(sum(accs[a]["count"] * _COMPONENT_BYTES.get(accs[a]["componentType"], 4)
                       * _COMPONENTS.get(accs[a]["type"], 1) for a in used))
    except (KeyError, IndexError, TypeError):
        return None
