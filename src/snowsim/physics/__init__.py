"""Compiled kernels: one module per force family, named after its method.

Every function here takes flat NumPy arrays (never objects) and is compiled
with Numba; the stages (``snowsim.stages``) are their launchers.  Parallel
loops write only to their own particle's slot.

Which kernels are parallel: those with a neighbour loop, the per-iteration
kernels of the conjugate-gradient solve and the yield laws (``parallel=True``);
the once-per-step elementwise kernels (kick, drift, clamps, copies) are serial,
because a serial kernel compiles about three times faster and, at scene sizes,
runs faster than a parallel launch costs (docs/performance.md).
"""

FASTMATH = {"reassoc", "contract", "arcp"}  # a set: Numba accepts no frozenset
"""LLVM fast-math flags of the neighbour-pair kernels that a benchmark showed to gain from them.

reassoc (reorder sums), contract (fused multiply-add), arcp (multiply by a
reciprocal).  Not nsz (ignore the sign of zero): with reassoc and nsz together,
Numba 0.68 compiled a parallel loop fresh and loaded the same loop from its cache
as code that sums the pairs in different orders (the hourglass control and the
sintering force differed in the last bits), so a run's bits depended on whether
its kernels had been compiled before; without nsz they agree, and every kernel
ran within 3 % of its speed with it (interleaved, stomp, 1 thread).
tests/test_regression.py checks fresh against cached kernels (marked slow: run it with
``-m ""`` after changing these flags or Numba).  Deliberately not ``nnan``/``ninf``:
a NaN must still propagate so a blown-up run is caught by the step's finiteness
check.  Results move at the float32 rounding level (relative 1e-7..1e-6).
Measured per kernel on the stomp scene (docs/performance.md): density 1.4-1.6x,
velocity gradient 1.2-1.4x, heat 1.2-1.35x, pair gradients, stress divergence,
Jacobi diagonal 1.15x (now the 3x3 block preconditioner, which kept the flags
unmeasured), and the branch-free sintering loop (1.5-2x together with
its rewrite); the neighbour scan and the coupling gained nothing and stay
without.  Numba's cache keys on each kernel's own file: after editing these
flags delete ``physics/__pycache__`` or the old machine code is reused.
"""

SNOW = 0
"""Phase index of snow particles (``State.phase``)."""

OBJECT = 1
"""Phase index of rigid-body (object) particles: they move with their body, every kernel that
treats "the material" (pressure mobility, viscosity rows, contacts) tests ``phase == OBJECT``.
A new phase (meltwater, index 2) is then material in every kernel that does not test for it
explicitly.  Kernels read these as compile-time constants (Numba freezes module globals): after
changing one delete ``physics/__pycache__``."""

WATER = 2
"""Phase index of meltwater: a snow particle whose liquid fraction w reached 1 (``melting``,
``physics.phase_change_enthalpy``); it turns back into snow when w drops below 1."""

PHASE_NAMES = ("snow", "object", "water")
"""Names of the phase indices, written to every frame (``material_names``)."""
