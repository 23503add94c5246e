"""Choose which animations play: ``--animation INDEX|NAME|all``."""

from __future__ import annotations

from ..errors import AnimbakeError
from ..model import Clip, Model


def select_clips(model: Model, spec: str | int | None) -> list[Clip]:
    """The clips named by ``spec``, in file order.

    Parameters
    ----------
    spec : str or int or None
        ``"all"`` (every animation, played together on one timeline), an
        index (``0`` is the default), or an animation name. ``None`` means
        the default, index 0. A file without animations yields ``[]`` for
        the default and for ``all``.

    Raises
    ------
    AnimbakeError
        For an index out of range or a name that no animation has, and for
        a selection that includes a broken animation (``all`` included: it
        names the broken one, never plays the rest silently).
    """
    return _checked(_select(model, spec))


def _checked(clips: list[Clip]) -> list[Clip]:
    for c in clips:
        if c.broken:
            others = [str(x.index) for x in clips if not x.broken]
            hint = (f"; select the others with --animation ({', '.join(others)})"
                    if len(clips) > 1 and others else "")
            raise AnimbakeError(f"animation {c.index}" + (f" ('{c.name}')" if c.name else "")
                                + f" is broken: {c.broken}{hint}")
    return clips


def _select(model: Model, spec) -> list[Clip]:
    clips = model.clips
    if spec is None:
        spec = "0"
    spec = str(spec)
    if spec == "all":
        return list(clips)
    if spec.lstrip("-").isdigit():
        i = int(spec)
        if not clips and i == 0:
            return []
        if not 0 <= i < len(clips):
            raise AnimbakeError(f"--animation {i}: the file has {len(clips)} animation(s)")
        return [clips[i]]
    named = [c for c in clips if c.name == spec]
    if not named:
        names = ", ".join(repr(c.name) for c in clips if c.name) or "none named"
        raise AnimbakeError(f"--animation {spec!r}: no animation has that name ({names})")
    return named[:1]


def merge_clips(clips: list[Clip]) -> tuple[Clip, list[str]]:
    """Play several clips together on one timeline.

    Where two selected clips drive the same node property, the later one in
    file order wins.

    Returns
    -------
    (clip, overrides) : the merged clip, and one line per overridden channel.
    """
    winner: dict[tuple, tuple] = {}
    overrides: list[str] = []
    for clip in clips:
        for ch in clip.channels:
            key = (ch.node, ch.path)
            if key in winner and winner[key][0] != clip.index:
                overrides.append(
                    f"node {ch.node} {ch.path}: animation {winner[key][0]} is overridden by "
                    f"animation {clip.index}")
            winner[key] = (clip.index, ch)
    props: dict[str, object] = {}  # KHR_animation_pointer tracks: the later clip wins too
    unsupported: dict[str, int] = {}
    for clip in clips:
        for tr in clip.properties:
            props[tr.pointer] = tr
        for pat, n in clip.unsupported.items():
            unsupported[pat] = unsupported.get(pat, 0) + n
    name = clips[0].name if len(clips) == 1 else "+".join(
        c.name or str(c.index) for c in clips)
    merged = Clip(name=name, index=clips[0].index if len(clips) == 1 else -1,
                  channels=[v[1] for v in winner.values()],
                  skipped=[s for c in clips for s in c.skipped],
                  properties=list(props.values()), unsupported=unsupported,
                  span=(min(c.start for c in clips), max(c.end for c in clips)))
    return merged, overrides
