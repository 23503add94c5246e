"""Which kernels run: the compiled C extensions, or their numpy oracles.

Every compiled kernel has a numpy oracle in :mod:`animbake.oracles`, with the
same name and signature as the wrapper that calls the kernel (the rule is in
docs/architecture.md, "Oracles"). A wrapper asks :func:`kernel` for its
extension module on every call and runs the oracle when the answer is None:

* when the extension was not built (an install without a C compiler: the
  build makes the extensions optional), with one
  :class:`~animbake.errors.AnimbakeNote` per process, when the first missing
  kernel is asked for (the command line prints it as ``note:``);
* when ``ANIMBAKE_BACKEND=numpy`` asks for the oracles.

``ANIMBAKE_BACKEND`` (read once per process, validated):

* ``auto`` (the default): compiled where built, numpy for what is missing;
* ``compiled``: a missing extension is an error instead of a fallback;
* ``numpy``: the oracles only (same results, slower: ``make bench``).
"""

from __future__ import annotations

import contextlib
import importlib
import os
from types import ModuleType

from .api.context import note
from .errors import AnimbakeError, UsageError

#: the environment variable that picks the backend
ENV = "ANIMBAKE_BACKEND"
#: the values it accepts
CHOICES = ("auto", "compiled", "numpy")

#: kernel name -> its extension module (one C file each, built by setup.py)
KERNELS = {
    "lbs": "animbake.skin._lbs",
    "world": "animbake.skeleton._world",
    "interp": "animbake.anim._interp",
    "refine": "animbake.baking._refine",
    "resolve": "animbake.rendering._resolve",
}

_choice: str | None = None                  # the validated ANIMBAKE_BACKEND, once read
_forced: str | None = None                  # set by use(): the tests run both backends
_modules: dict[str, ModuleType | None] = {}  # kernel -> module, None when not built
_missing: dict[str, str] = {}               # kernel -> why it could not be imported
_replaced: dict[str, ModuleType] = {}       # kernel -> another build (replace())
_noted: set[str] = set()                    # the kernel whose fallback was said (once)


def parse(value: str | None) -> str:
    """The backend ``ANIMBAKE_BACKEND=value`` asks for (None or empty: ``auto``).

    Raises
    ------
    UsageError
        For any other value than ``auto``, ``compiled`` or ``numpy``.
    """
    if value is None or value == "":
        return "auto"
    if value not in CHOICES:
        raise UsageError(f"{ENV}={value!r}: must be one of {', '.join(CHOICES)}")
    return value


def requested() -> str:
    """``auto``, ``compiled`` or ``numpy``: :func:`use`'s choice, else the
    environment's (read and validated once per process)."""
    global _choice
    if _forced is not None:
        return _forced
    if _choice is None:
        _choice = parse(os.environ.get(ENV))
    return _choice


def _load(name: str) -> ModuleType | None:
    if name in _replaced:
        return _replaced[name]
    if name not in _modules:
        try:
            _modules[name] = importlib.import_module(KERNELS[name])
        except ImportError as e:  # not built: the oracle runs instead
            _modules[name] = None
            _missing[name] = str(e)
    return _modules[name]


def kernel(name: str) -> ModuleType | None:
    """The compiled module of kernel ``name`` (a key of :data:`KERNELS`), or
    None when its numpy oracle is to run.

    Raises
    ------
    AnimbakeError
        When ``ANIMBAKE_BACKEND=compiled`` and the extension is not built.
    """
    choice = requested()
    if choice == "numpy":
        return None
    mod = _load(name)
    if mod is None and choice == "auto" and not _noted:
        _noted.add(name)  # said once per process, by the first kernel that falls back
        note(f"the compiled kernels are not installed ({KERNELS[name]}: {_missing[name]}; "
             "built without a C compiler?): using the numpy fallback, same results, slower "
             "(docs/install.md)", kind="numpy-fallback")
    if mod is None and choice == "compiled":
        raise AnimbakeError(f"{ENV}=compiled, but the compiled kernel {KERNELS[name]} is not "
                            f"installed ({_missing[name]}); reinstall with a C compiler, or "
                            f"unset {ENV} to use the numpy fallback")
    return mod


def kernels() -> dict[str, str]:
    """Kernel name -> ``compiled`` or ``numpy``: what runs for each."""
    return {k: "numpy" if kernel(k) is None else "compiled" for k in KERNELS}


def in_use() -> str:
    """``compiled`` (every kernel built and used), ``numpy`` (none) or ``mixed``."""
    used = set(kernels().values())
    return used.pop() if len(used) == 1 else "mixed"


def missing() -> list[str]:
    """The kernels whose extension could not be imported (every kernel is tried)."""
    for k in KERNELS:
        _load(k)
    return sorted(k for k in KERNELS if _modules.get(k) is None and k not in _replaced)


@contextlib.contextmanager
def use(choice: str):
    """Run the block with backend ``choice`` (``compiled`` or ``numpy``), as
    ``ANIMBAKE_BACKEND`` would choose it: the tests run the kernel-level tests
    on both backends in one process."""
    global _forced
    before = _forced
    _forced = parse(choice)
    try:
        yield
    finally:
        _forced = before


@contextlib.contextmanager
def replace(name: str, module: ModuleType):
    """Run the block with ``module`` (another build of kernel ``name``, e.g. the
    portable C path built by the tests) in place of the installed one."""
    before = _replaced.get(name)
    _replaced[name] = module
    try:
        yield
    finally:
        if before is None:
            _replaced.pop(name, None)
        else:
            _replaced[name] = before


def reset() -> None:
    """Read ``ANIMBAKE_BACKEND`` again on next use (after the environment changed)."""
    global _choice
    _choice = None
