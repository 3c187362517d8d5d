"""Numba's threading layer and thread count, chosen by snowsim instead of left to the machine.

Left alone, Numba takes the first layer it can load in the order TBB, OpenMP,
workqueue, so the same install behaves differently on a machine that happens to
have Intel TBB (it comes with Blender, ParaView, OpenCV and many other
packages): there, on a machine shared with other work, every step ran 2-4x
slower and the process could wait 20 s to minutes in TBB's shutdown after the
run had finished.  snowsim therefore takes OpenMP (GNU libgomp) where Numba can
load it and Numba's own ``workqueue`` pool (always available) elsewhere, never
TBB unless asked (measured: docs/performance.md, "Threading layer"), unless the
user chose otherwise:

* ``SNOWSIM_THREADING_LAYER`` / ``snowsim run --threading-layer``: ``workqueue``,
  ``omp`` or ``tbb``;
* ``SNOWSIM_THREADS`` / ``snowsim run --threads``: the number of threads (at most
  ``NUMBA_NUM_THREADS``, by default the machine's cores);
* a ``NUMBA_THREADING_LAYER`` set in the environment is respected as it is.

The layer must be chosen before the first parallel kernel runs; ``configure``
is called when snowsim is imported and again by the command line.  Setting the thread
count launches Numba's pool, which fixes the layer, so at import ``SNOWSIM_THREADS`` is
only checked and kept: a ``Simulation`` applies it (``apply_pending``), after the command
line has had its say on the layer.  What a run
used is written to ``summary.json`` (``threading``).
"""

from __future__ import annotations

import os

LAYERS = ("workqueue", "omp", "tbb")
"""Layers a user may choose (Numba's names)."""

DEFAULT_PRIORITY = ["omp", "workqueue", "tbb"]
"""Numba's ``THREADING_LAYER_PRIORITY`` when the user chose no layer: the first that loads is used
(workqueue always loads, so TBB is never reached)."""


ENV_LAYER = "SNOWSIM_THREADING_LAYER"
ENV_THREADS = "SNOWSIM_THREADS"

_pending: list[int] = []
"""The thread count of $SNOWSIM_THREADS read at import, not yet applied (at most one entry)."""


class ThreadingError(ValueError):
    """A threading layer or thread count that cannot be used (the message says why)."""


def configure(layer: str | None = None, threads: int | None = None, defer: bool = False) -> None:
    """Select the threading layer (argument, else $SNOWSIM_THREADING_LAYER, else $NUMBA_THREADING_LAYER
    if set, else the first of ``DEFAULT_PRIORITY`` that loads) and the thread count (argument, else
    $SNOWSIM_THREADS, else all).

    defer: keep the thread count for ``apply_pending`` instead of setting it now (which would
    launch Numba's pool and with it fix the layer).

    Raises ThreadingError for an unknown layer, a thread count out of range, or a layer that
    can no longer be changed because Numba's threads are already running another one.
    """
    import numba

    chosen = layer or os.environ.get(ENV_LAYER)
    if chosen is None and not os.environ.get("NUMBA_THREADING_LAYER"):  # else the user's Numba setting stands
        _use_default_priority()
    if chosen is not None:
        if chosen not in LAYERS:
            source = "--threading-layer" if layer else ENV_LAYER
            raise ThreadingError(f"{source}: unknown threading layer {chosen!r}; allowed: {', '.join(LAYERS)}")
        running = _running_layer()
        if running is not None and running != chosen:
            raise ThreadingError(f"threading layer {chosen!r} requested, but Numba already runs {running!r} "
                                 f"in this process (choose it before the first parallel kernel runs)")
        numba.config.THREADING_LAYER = chosen
    text = threads if threads is not None else os.environ.get(ENV_THREADS)
    if text is not None:
        source = "--threads" if threads is not None else ENV_THREADS
        try:
            k = int(text)
        except (TypeError, ValueError):
            raise ThreadingError(f"{source}: must be a whole number, got {text!r}") from None
        most = numba.config.NUMBA_NUM_THREADS
        if not 1 <= k <= most:
            raise ThreadingError(f"{source}: must be in [1, {most}] (NUMBA_NUM_THREADS), got {k}")
        _pending.clear()
        if defer:
            _pending.append(k)
        else:
            numba.set_num_threads(k)


def apply_pending() -> None:
    """Set the thread count ``configure(defer=True)`` kept (for this thread, as Numba counts them)."""
    import numba

    if _pending:
        numba.set_num_threads(_pending.pop())


def configure_at_import() -> None:
    """``configure()`` for ``import snowsim``: a bad $SNOWSIM_THREADING_LAYER or $SNOWSIM_THREADS is
    a warning here (the command line reports it as an error), and the default layer is used."""
    import warnings

    try:
        configure(defer=True)
    except ThreadingError as e:
        warnings.warn(f"snowsim: {e}; using snowsim's default threading layer and all threads", stacklevel=3)
        _use_default_priority()


def _use_default_priority() -> None:
    """Numba's layer: the first of ``DEFAULT_PRIORITY`` that loads (unless its pool already runs)."""
    import numba

    if _running_layer() is None:
        numba.config.THREADING_LAYER = "default"
        numba.config.THREADING_LAYER_PRIORITY = list(DEFAULT_PRIORITY)


def _running_layer() -> str | None:
    """The layer Numba's thread pool was launched with, or None while none is running."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:  # not launched yet
        return None


def report() -> dict:
    """What this process uses: {"layer", "threads", "max_threads"} (the layer is None until a
    parallel kernel has run)."""
    import numba

    return {"layer": _running_layer(), "threads": numba.get_num_threads(),
            "max_threads": numba.config.NUMBA_NUM_THREADS}
