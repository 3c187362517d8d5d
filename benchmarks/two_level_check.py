"""Would a coarse-space correction help the viscosity solve?  One step's solve, with an additive
two-level preconditioner built by brute force.

usage: python benchmarks/two_level_check.py heat-drop --at 1.0 [--aggregate 3] [--coarse-hourglass]
       python benchmarks/two_level_check.py stomp --at 0.6 --aggregate 2 3 4

Takes the implicit viscosity solve of the first step at or after ``--at`` (as
``preconditioner_check.py`` does), and on that one linear system ``A u = b`` (free rows; object
and held rows given) runs preconditioned conjugate gradients in float64 numpy with

* ``block``: the solver's own block-Jacobi preconditioner B^-1 (``block_preconditioner``);
* ``two-level``: ``B^-1 r + P A_c^-1 P^T r``, P the piecewise-constant prolongation from
  aggregates (cubes of ``--aggregate`` particle spacings, each velocity component apart) and
  ``A_c = P^T A P`` the Galerkin coarse operator, built by applying the operator to every coarse
  basis vector (3 per aggregate: a check, not a method; without ``--coarse-hourglass`` the
  hourglass control is left out of A_c, as a cheap analytic build would leave it); with
  ``--analytic`` A_c is also built without applying the operator (``coarse_galerkin.py``), its
  difference from the brute-force one printed, and the analytic one used.

For each it prints the error |u - u*| / |v* - u*| over the free rows (u* a tight solution)
after 0, 2, 4, 6, 10, 20 and 30 iterations, from v* and from the warm start, and where the
scene's stopping rule (the preconditioned residual below ``tolerance`` times that at v*, in the
preconditioner's own norm) stops it.  docs/performance.md (the viscosity solve's section) quotes it.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from preconditioner_check import _blocks6, _capture

import snowsim

CHECKPOINTS = (0, 2, 4, 6, 10, 20, 30)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--at", type=float, default=1.0, help="simulated time of the solve checked [s]")
    ap.add_argument("--aggregate", type=float, nargs="+", default=[3.0], help="aggregate edge [spacings]")
    ap.add_argument("--coarse-hourglass", action="store_true", help="keep the hourglass control in A_c")
    ap.add_argument("--override", type=json.loads, default=None, help="scene keys to merge (JSON)")
    ap.add_argument("--analytic", action="store_true",
                    help="also build A_c analytically (coarse_galerkin.py), print its difference from the "
                         "brute-force one (without the hourglass control) and use it")
    a = ap.parse_args()
    scene = snowsim.load_scene(a.scene, a.override)
    solver, args, a_prev = _capture(scene, a.at)
    m, dt, v_star = args["m"], args["dt"], args["v_star"]
    rho, eta, ns, nb, gw = args["rho"], args["eta"], args["nbr_start"], args["nbr"], args["grad_w"]
    n = m.shape[0]
    tol = scene.config["snow"]["viscosity"]["tolerance"]

    def production(tolerance, warm):
        """The solver's own solve (sets its given rows, preconditioner and contact matrix)."""
        kw = {k: (v.copy() if isinstance(v, np.ndarray) and k in ("eta", "u") else v) for k, v in args.items()}
        kw.update(yield_law=None, eta_updates=0, a_prev=a_prev.copy() if warm and a_prev is not None else None)
        t0, m0 = solver.tol, solver.max_iter
        solver.tol, solver.max_iter = tolerance, 5000
        try:
            it = solver.solve(**kw)
        finally:
            solver.tol, solver.max_iter = t0, m0
        return it, kw["u"].astype(np.float64)

    _, ref = production(1e-7, False)
    free = solver._given == 0
    out = np.zeros_like(v_star)

    def apply(u):
        """A u on the free rows (0 on given rows)."""
        solver._apply(m, rho, eta, ns, nb, gw, 1.0 / dt, u.astype(v_star.dtype), out)
        y = out.astype(np.float64)
        y[~free] = 0.0
        return y

    vs = v_star.astype(np.float64)
    b = m[:, None].astype(np.float64) * vs / dt
    if solver._use_ac:  # the contacts' matrix in the mass term
        b = np.einsum("nij,nj->ni", _blocks6(solver._ac.astype(np.float64)), b)
    b = b - apply(np.where(free[:, None], 0.0, vs))  # A_ff u_f = b_f - A_fg u_g
    b[~free] = 0.0

    def apply_free(u):
        return apply(np.where(free[:, None], u, 0.0))

    pinv = _blocks6(solver.pinv.astype(np.float64))

    def block(r):
        z = np.einsum("nij,nj->ni", pinv, r)
        z[~free] = 0.0
        return z

    def error(u):
        return np.linalg.norm((u - ref)[free]) / np.linalg.norm((vs - ref)[free])

    def pcg(u0, prec, iters, stop):
        r0 = b - apply_free(np.where(free[:, None], vs, 0.0))
        target = tol**2 * float((r0 * prec(r0)).sum())
        u = np.where(free[:, None], u0, 0.0)
        r = b - apply_free(u)
        z = prec(r)
        p, rz = z.copy(), float((r * z).sum())
        errs = [error(np.where(free[:, None], u, ref))]
        for it in range(iters):
            if stop and rz <= target:
                return it, errs[-1]
            ap_ = apply_free(p)
            alpha = rz / float((p * ap_).sum())
            u += alpha * p
            r -= alpha * ap_
            z = prec(r)
            rz_new = float((r * z).sum())
            p = z + (rz_new / rz) * p
            rz = rz_new
            errs.append(error(np.where(free[:, None], u, ref)))
        return (iters, errs[-1]) if stop else errs

    starts = [("from v*", vs)]
    if a_prev is not None:
        starts.append(("warm", vs + dt * a_prev.astype(np.float64)))
    spacing = scene.config["snow"]["spacing"]
    x = solver.op._x
    print(f"{a.scene} at t = {a.at} s: {int(free.sum())} free of {n} particles, dt = {dt * 1e3:.3f} ms, "
          f"tolerance {tol:g}")
    precs = [("block", block, None)]
    for edge in a.aggregate:
        cell = np.floor(x[free] / (edge * spacing)).astype(np.int64)
        _, agg_free = np.unique(cell, axis=0, return_inverse=True)
        agg_free = agg_free.reshape(-1)
        na = int(agg_free.max()) + 1
        beta0 = solver.op.beta
        if not a.coarse_hourglass:
            solver.op.beta = 0.0
        coarse = np.zeros((3 * na, 3 * na))
        try:
            for k in range(na):
                for c in range(3):
                    e = np.zeros((n, 3))
                    e[np.flatnonzero(free)[agg_free == k], c] = 1.0
                    y = apply_free(e)[free]
                    for c2 in range(3):
                        coarse[c2::3, 3 * k + c] = np.bincount(agg_free, weights=y[:, c2], minlength=na)
        finally:
            solver.op.beta = beta0
        if a.analytic:
            from coarse_galerkin import coarse_matrix

            agg = np.full(n, -1, dtype=np.int64)
            agg[free] = agg_free
            op = solver.op
            analytic = np.zeros_like(coarse)
            coarse_matrix(m, rho, eta, ns, nb, gw, op.minv if op.corrected else None, agg, dt, solver._use_ac,
                          solver._ac, analytic)
            dev = np.abs(analytic - coarse).max() / np.abs(coarse).max()
            print(f"  edge {edge:g}: analytic A_c against brute force{' (with the control)' * a.coarse_hourglass}: "
                  f"max |difference| / max |A_c| = {dev:.1e}")
            coarse = analytic
        coarse_inv = np.linalg.inv(0.5 * (coarse + coarse.T))

        def two_level(r, agg=agg_free, na=na, cinv=coarse_inv):
            rc = np.stack([np.bincount(agg, weights=r[free, c], minlength=na) for c in range(3)], 1).reshape(-1)
            z = block(r)
            z[free] += (cinv @ rc).reshape(na, 3)[agg]
            return z

        precs.append((f"two-level {edge:g} ({na} aggregates)", two_level, na))
    for label, u0 in starts:
        for name, prec, _ in precs:
            errs = pcg(u0, prec, max(CHECKPOINTS), False)
            its, err = pcg(u0, prec, 1000, True)
            print(f"  {label:8s} {name:28s} error at {'/'.join(map(str, CHECKPOINTS))} iterations: "
                  + " ".join(f"{errs[k]:.1e}" for k in CHECKPOINTS) + f"; stops at {its} ({err:.1e})")


if __name__ == "__main__":
    main()
