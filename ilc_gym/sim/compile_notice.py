"""One line on stderr when a trial kernel compiles, so a first call is not a silent wait.

The kernels are compiled by numba on first use and cached on disk (``__pycache__``, or
``NUMBA_CACHE_DIR``); a fresh install compiles once. numba announces every compilation
that misses the cache (the ``numba:compile`` event; loading from the cache raises
none). The first such compilation of a kernel module in a process prints::

    ilc-gym: compiling the continuous trial kernel (once; later runs load it from the
    cache), up to about 20 s

Set ``ILC_GYM_QUIET_COMPILE=1`` to silence it. The estimates are the cold times of
``experiments/bench_cold_start.py`` on a 2-core machine.
"""

from __future__ import annotations

import os
import sys

from numba.core import event

__all__ = ["install"]

#: kernel module's name (its last dotted part, in package ilc_gym) -> (what the user is
#: told compiles, seconds to expect)
KERNELS: dict[str, tuple[str, int]] = {
    "kernel": ("continuous trial kernel", 20),
    "digital_kernel": ("digital trial kernel", 20),
    "digital_simd": ("SIMD digital trial kernel", 20),
}


class _Notice(event.Listener):
    """Prints the first compilation of each kernel module in this process."""

    def __init__(self) -> None:
        self.told: set[str] = set()

    def on_start(self, ev: event.Event) -> None:
        dispatcher = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", None)
        if not isinstance(module, str) or not module.startswith("ilc_gym."):
            return
        name = module.rsplit(".", 1)[-1]
        if name not in KERNELS or name in self.told:
            return
        self.told.add(name)
        if os.environ.get("ILC_GYM_QUIET_COMPILE"):
            return
        what, seconds = KERNELS[name]
        print(
            f"ilc-gym: compiling the {what} (once; later runs load it from the cache), "
            f"up to about {seconds} s",
            file=sys.stderr,
            flush=True,
        )

    def on_end(self, ev: event.Event) -> None:
        pass


_LISTENER: _Notice | None = None


def install() -> None:
    """Register the notice with numba (once per process; idempotent)."""
    global _LISTENER
    if _LISTENER is None:
        _LISTENER = _Notice()
        event.register("numba:compile", _LISTENER)
