"""How well the viscosity solve's block preconditioner reads the operator: one step's solve, checked.

usage: python benchmarks/preconditioner_check.py stomp --at 1.5
       python benchmarks/preconditioner_check.py heat-drop --at 0.15 \
           --override '{"snow": {"viscosity": {"hourglass_control": 0}}}'

Runs the scene to ``--at`` simulated seconds and takes the implicit viscosity solve of the next
step (its arguments and the warm start it was given).  Then, on that one linear system:

* the exact 3x3 diagonal blocks of the operator, from applying it to every unit vector (3 n
  applications: about 15 s for 4,400 particles on 2 cores), against the blocks of
  ``viscosity_herschel_bulkley.block_preconditioner``: quantiles over the free particles of
  trace(kernel block) / trace(exact block) (a uniform factor does not change CG; the spread does);
* a reference solution at tolerance 1e-7;
* CG iterations to the scene's tolerance, from v* and from the warm start, with the kernel's
  blocks and with the exact ones, and each result's error |u - u*| / |v* - u*| over the free rows
  (and the warm guess's own error).

The stopping test is relative to the residual at v* in the preconditioner's own norm, so two
preconditioners are compared by iterations *and* error, not iterations alone.
docs/performance.md (the viscous operator's section) was measured with it.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

import snowsim
from snowsim.physics import viscosity_herschel_bulkley as hb

SOLVE_ARGS = ("m", "rho", "eta", "nbr_start", "nbr", "grad_w", "dt", "v_star", "u", "phase", "a_prev", "contact",
              "yield_law", "eta_updates", "held", "noslip")
"""``ImplicitViscosity.solve``'s parameters in order (to name the captured arguments)."""


def _capture(scene, at):
    """(solver, arguments by name, a copy of the warm start) of the first solve at or after ``at``,
    the solver's operator bound again to that step (copies of its positions, correction matrices and
    held particles: the run goes on to the end of its 5 ms chunk, which moves and rebinds them)."""
    seen = {}
    original = hb.ImplicitViscosity.solve

    def spy(self, *args, **kw):
        named = dict(zip(SOLVE_ARGS, args, strict=False), **kw)
        if not seen and clock[0] >= at - 1e-12:
            a_prev = named.get("a_prev")
            op = self.op  # its binding to this step (the run goes on to the chunk's end and rebinds it)
            seen.update(solver=self, args={k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in named.items()},
                        a_prev=None if a_prev is None else a_prev.copy(), x=op._x.copy(), minv=op.minv.copy(),
                        held=None if op._held is None else op._held.copy())
        return original(self, *args, **kw)

    clock = [0.0]
    hb.ImplicitViscosity.solve = spy
    try:
        sim = snowsim.Simulation(scene)
        while not seen and sim.state.time < at + 1.0:
            sim.advance(0.005)
            clock[0] = sim.state.time
    finally:
        hb.ImplicitViscosity.solve = original
    if not seen:
        raise SystemExit(f"no implicit viscosity solve at or after {at} s")
    op = seen["solver"].op  # bound again to the captured step's positions and correction matrices
    op._x, op._held = seen["x"], seen["held"]
    op.minv[:] = seen["minv"]
    return seen["solver"], seen["args"], seen["a_prev"]


SYM6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
"""The (n, 6) symmetric layout of ``pinv``: xx, xy, xz, yy, yz, zz."""


def _blocks6(p6):
    """(n, 6) symmetric -> (n, 3, 3)."""
    out = np.zeros((p6.shape[0], 3, 3))
    for k, (a, b) in enumerate(SYM6):
        out[:, a, b] = out[:, b, a] = p6[:, k]
    return out


def _sym6(blocks):
    """(n, 3, 3) symmetric -> (n, 6)."""
    return np.stack([blocks[:, a, b] for a, b in SYM6], 1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--at", type=float, default=1.5, help="simulated time of the solve checked [s]")
    ap.add_argument("--override", type=json.loads, default=None, help="scene keys to merge (JSON)")
    a = ap.parse_args()
    solver, args, a_prev = _capture(snowsim.load_scene(a.scene, a.override), a.at)
    op = solver.op
    m, dt, v_star = args["m"], args["dt"], args["v_star"]
    n = m.shape[0]
    kernel_pc = op.preconditioner
    forced = {}

    def preconditioner(*pc_args):  # the kernel's blocks, or forced ones on the free rows
        kernel_pc(*pc_args)
        if "pinv" in forced:
            free = solver._given == 0
            pc_args[-1][free] = forced["pinv"][free]

    op.preconditioner = preconditioner

    def solve(warm, tol=None, max_iter=None):
        kw = {k: (v.copy() if isinstance(v, np.ndarray) and k in ("eta", "u") else v) for k, v in args.items()}
        kw.update(yield_law=None, eta_updates=0, a_prev=None if not warm or a_prev is None else a_prev.copy())
        tol0, max0 = solver.tol, solver.max_iter
        if tol is not None:
            solver.tol, solver.max_iter = tol, 5000
        if max_iter is not None:
            solver.max_iter = max_iter
        try:
            it = solver.solve(**kw)
        finally:
            solver.tol, solver.max_iter = tol0, max0
        return it, kw["u"]

    _, ref = solve(False, 1e-7)
    free = solver._given == 0
    kernel_blocks = np.linalg.inv(_blocks6(solver.pinv.astype(np.float64)))
    exact = np.zeros((n, 3, 3))
    e = np.zeros_like(v_star)
    out = np.zeros_like(v_star)
    for i in range(n):  # the operator's columns, read at their own row
        for c in range(3):
            e[i, c] = 1.0
            solver._apply(m, args["rho"], args["eta"], args["nbr_start"], args["nbr"], args["grad_w"], 1.0 / dt, e,
                          out)
            exact[i, :, c] = out[i]
            e[i, c] = 0.0
    exact = 0.5 * (exact + exact.transpose(0, 2, 1))
    ratio = np.trace(kernel_blocks, axis1=1, axis2=2)[free] / np.trace(exact, axis1=1, axis2=2)[free]
    q = [0, 1, 5, 50, 95, 99, 100]
    print(f"{a.scene} at t = {a.at} s: {int(free.sum())} free of {n} particles, dt = {dt * 1e3:.3f} ms")
    print("  trace(kernel block) / trace(exact block), quantiles "
          f"{'/'.join(map(str, q))} %: {np.round(np.percentile(ratio, q), 3).tolist()}")
    exact6 = _sym6(np.linalg.inv(exact))
    d0 = np.linalg.norm((v_star - ref)[free].astype(np.float64))
    if a_prev is not None:
        _, u = solve(True, max_iter=0)
        err = np.linalg.norm((u - ref)[free].astype(np.float64)) / d0
        print(f"  the warm guess alone (no iteration): error {err:.2e}")
    for warm in (False, True):
        for label in ("kernel", "exact"):
            forced.clear()
            if label == "exact":
                forced["pinv"] = exact6.astype(solver.pinv.dtype)
            it, u = solve(warm)
            err = np.linalg.norm((u - ref)[free].astype(np.float64)) / d0
            print(f"  {'warm start' if warm else 'from v*':10s} {label:6s} blocks: {it:3d} CG iterations, "
                  f"error {err:.2e}")
    op.preconditioner = kernel_pc


if __name__ == "__main__":
    main()
