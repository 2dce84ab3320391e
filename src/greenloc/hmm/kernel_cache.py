"""Where numba keeps the compiled kernels on disk, decided before they compile.

numba picks the cache folder of a function when it is decorated with ``cache=True``
(:mod:`numba.core.caching`, its locators in this order): ``NUMBA_CACHE_DIR`` when
set and writable, else the ``__pycache__`` folder next to the source when writable,
else the user's cache folder (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``) when
it can be made. With none of them (a read-only install and no writable home, as
under systemd's ``ProtectSystem=strict`` and ``ProtectHome=true``) numba raises
``RuntimeError: cannot cache function ...: no locator available`` at import.

The kernels are decorated with :func:`kernel`: cached where numba's locators say
when one applies, else compiled without a cache (again in every process), which a
:class:`KernelCacheWarning` says at the first compile. :func:`use_folder` gives the
uncached kernels a folder of the caller's before they compile (``greenloc serve``
its state folder).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba import config, njit
from numba.core import event

_config: Any = config
"""numba's settings (set from the NUMBA_ variables, so not known to the type checker)."""

class KernelCacheWarning(UserWarning):
    """numba has no folder to cache the compiled kernels in: they compile in every
    process."""


_kernels: list[Any] = []
_uncached: dict[int, str] = {}
"""id of each kernel numba found no cache folder for -> numba's message."""
_warned: list[bool] = []


def kernel(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``, cached on disk where numba can (see the module)."""

    def decorate(fn: Callable[..., Any]) -> Any:
        dispatcher = njit(**options)(fn)
        _kernels.append(dispatcher)
        _enable(dispatcher)
        return dispatcher

    return decorate


def _enable(dispatcher: Any) -> None:
    try:
        dispatcher.enable_caching()  # numba's locators, as cache=True would
    except RuntimeError as exc:  # "cannot cache function ...: no locator available ..."
        _uncached[id(dispatcher)] = str(exc)
    else:
        _uncached.pop(id(dispatcher), None)


def use_folder(folder: str | Path) -> None:
    """Cache the kernels that numba found no folder for in ``folder`` (made if
    missing); those it cannot write to stay uncached. Call it before they compile: a
    kernel compiled already keeps its code for this process only."""
    if not _uncached:
        return
    saved = _config.CACHE_DIR
    _config.CACHE_DIR = str(folder)  # what NUMBA_CACHE_DIR sets; read as a locator is made
    try:
        for dispatcher in _kernels:
            if id(dispatcher) in _uncached:
                _enable(dispatcher)
    finally:
        _config.CACHE_DIR = saved


def cache_folders() -> list[str]:
    """The folders the kernels are cached in (one, normally); empty when none is."""
    return sorted({str(d.stats.cache_path) for d in _kernels if id(d) not in _uncached})


def describe() -> str:
    """Where the kernels are cached, as one phrase for a log."""
    folders = cache_folders()
    if not _uncached:
        return f"numba cache {', '.join(folders)}"
    return (f"numba cache off for {len(_uncached)} of {len(_kernels)} kernels "
            f"(no writable folder; set NUMBA_CACHE_DIR)")


class _FirstUncachedCompile(event.Listener):
    """Warns once, as the first kernel without a cache starts compiling."""

    def on_start(self, ev: event.Event) -> None:
        why = _uncached.get(id(ev.data["dispatcher"]))
        if why is None or _warned:
            return
        _warned.append(True)
        warnings.warn(f"numba cannot cache greenloc's compiled kernels (NUMBA_CACHE_DIR "
                      f"unset or not writable, nor the package's __pycache__ folder nor the "
                      f"user's cache folder: {why}): they compile again in every process, for "
                      f"tens of seconds; set NUMBA_CACHE_DIR to a writable folder",
                      KernelCacheWarning, stacklevel=2)

    def on_end(self, ev: event.Event) -> None:
        pass


event.register("numba:compile", _FirstUncachedCompile())
