"""Joint matching by name, shared by ``retarget`` and ``attach``.

Input -> output example::

    source "mixamorig:LeftUpLeg", target "Armature|left_up_leg"
    -> both normalise to "leftupleg": matched

A name is normalised by dropping everything up to the last ``:`` or ``|``
(rig prefixes such as ``mixamorig:``, ``mixamorig1:``, ``Armature|``), then
every ``_``, ``.``, ``-`` and space, then lower-casing. A ``--map`` JSON
object (source name -> target name) overrides the automatic match for the
names it lists.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from .. import defaults
from ..errors import AnimbakeError
from ..fsutil import read_side_file
from ..model import Model
from ..sidefiles import check_text, parse_json

_SEPARATORS = re.compile(r"[\s_.\-]+")


def normalize_name(name: str) -> str:
    """Rig-independent form of a joint name (see module doc)."""
    s = name
    for sep in (":", "|"):
        if sep in s:
            s = s.rsplit(sep, 1)[1]
    return _SEPARATORS.sub("", s).lower()


def find_nodes(names: list[str], query: str, option: str, nodes=None) -> list[int]:
    """The nodes a name given on the command line means, matched as joints are.

    The nodes named exactly ``query``, else the one node whose name normalises
    to the same form (:func:`normalize_name`: ``Hips`` finds ``mixamorig:Hips``),
    else none (``[]``).

    Parameters
    ----------
    names : every node's name (node index -> name)
    option : the option the name came from, for the error (``--node``, ``--to``)
    nodes : node indices to search (default: all)

    Raises
    ------
    AnimbakeError
        When several nodes normalise to the name: it lists them.
    """
    nodes = range(len(names)) if nodes is None else nodes
    exact = [i for i in nodes if names[i] == query]
    if exact:
        return exact
    key = normalize_name(query)
    if not key:
        return []
    same = [i for i in nodes if normalize_name(names[i]) == key]
    if len(same) > 1:
        shown = ", ".join(repr(names[i]) for i in same[:8])
        more = f" and {len(same) - 8} more" if len(same) > 8 else ""
        raise AnimbakeError(f"{option} {query!r}: {len(same)} nodes match ({shown}{more}); "
                            "give the full name")
    return same


def joint_nodes(model: Model) -> list[int]:
    """Node indices of the model's joints: every skin's joints (file order), else all nodes."""
    out: list[int] = []
    seen = set()
    for s in model.skins:
        for j in s.joints:
            j = int(j)
            if j not in seen:
                seen.add(j)
                out.append(j)
    if not out:
        out = list(range(model.rig.count))
    return out


@dataclass
class JointMap:
    """A source -> target joint mapping.

    Attributes
    ----------
    pairs : dict source node -> target node
    unmapped_source, unmapped_target : list of node indices
    by_map : source nodes whose match came from ``--map``
    """

    pairs: dict
    unmapped_source: list
    unmapped_target: list
    by_map: set = field(default_factory=set)

    def report(self, src: Model, dst: Model) -> dict:
        sn, tn = src.rig.names, dst.rig.names
        return {
            "mapping": [{"source": sn[s], "target": tn[t],
                         "how": "map" if s in self.by_map else "name"}
                        for s, t in self.pairs.items()],
            "unmatched_source": [sn[s] for s in self.unmapped_source],
            "unmatched_target": [tn[t] for t in self.unmapped_target],
        }


def load_map(path: str | None) -> dict:
    """Read a ``--map`` file: a JSON object of source name -> target name."""
    if path is None:
        return {}
    # a regular file only (a FIFO never blocks), size capped, the side-file JSON rules
    where = f"--map {path}"
    data = parse_json(read_side_file(path, where, defaults.MAX_SIDE_FILE_BYTES), where)
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                             for k, v in data.items()):
        raise AnimbakeError(f"--map {path}: must be a JSON object of source joint name -> "
                            "target joint name (strings)")
    for k, v in data.items():
        check_text(k, where)
        check_text(v, where)
    return data


def match_joints(src: Model, dst: Model, explicit: dict | None = None,
                 src_nodes: list[int] | None = None, dst_nodes: list[int] | None = None,
                 where: str = "--map") -> JointMap:
    """Match the joints of ``src`` to those of ``dst`` by normalised name.

    Parameters
    ----------
    explicit : dict source name -> target name, optional
        Overrides (``--map``). A name in it that names no joint is an error.
    src_nodes, dst_nodes : node indices to match (default :func:`joint_nodes`)

    Raises
    ------
    AnimbakeError
        A ``--map`` name that is no joint, or two source joints whose names
        normalise to the same target joint.
    """
    explicit = explicit or {}
    sj = joint_nodes(src) if src_nodes is None else list(src_nodes)
    dj = joint_nodes(dst) if dst_nodes is None else list(dst_nodes)
    s_by_name = {src.rig.names[n]: n for n in reversed(sj)}
    d_by_name = {dst.rig.names[n]: n for n in reversed(dj)}
    bad_s = [k for k in explicit if k not in s_by_name]
    bad_d = [v for v in explicit.values() if v not in d_by_name]
    if bad_s:
        raise AnimbakeError(f"{where}: no source joint named {', '.join(map(repr, bad_s))}")
    if bad_d:
        raise AnimbakeError(f"{where}: no target joint named {', '.join(map(repr, bad_d))}")
    d_norm: dict[str, int] = {}
    for n in dj:
        key = normalize_name(dst.rig.names[n])
        if key:
            d_norm.setdefault(key, n)
    pairs: dict[int, int] = {}
    by_map = set()
    taken = {d_by_name[v] for v in explicit.values()}
    for n in sj:
        name = src.rig.names[n]
        if name in explicit:
            pairs[n] = d_by_name[explicit[name]]
            by_map.add(n)
            continue
        t = d_norm.get(normalize_name(name)) if normalize_name(name) else None
        if t is not None and t not in taken:
            pairs[n] = t
            taken.add(t)
    used_t = set(pairs.values())
    return JointMap(pairs, [n for n in sj if n not in pairs],
                    [n for n in dj if n not in used_t], by_map)
