"""The solver: one time step as a flat list of kernel launches, and the run loop.

Step (paper §2.6, symplectic Euler):

1. sort particles into neighbour-grid cell order, build the neighbour list;
2. density by summation (snow and object particles alike), pressure (explicit
   pressure solver: from this density);
3. heat rates, eq. (9)-(10); shear rate -> effective viscosity (yield model;
   with eta updates in the implicit viscosity solve, the eta that solve left,
   which is that of the velocity it returned);
4. acceleration = pressure (explicit solver) + gravity + sintering (8) + walls
   + snow-object coupling (7) (+ viscosity if explicit);
5. adaptive time step from the CFL, force, contact (explicit contacts),
   acoustic (implicit pressure), heat and (explicit) viscous limits;
6. v* = v + dt a; then, each where chosen implicit:
   contacts (``contact_solver = "implicit"``): each snow particle's contact
   springs by linearised backward Euler, leaving its 3x3 contact matrix for
   the solves below; pressure (``pressure_solver = "implicit"``): backward
   Euler by relaxed Jacobi, its push passed through the contact matrices;
   viscosity (implicit): backward Euler by CG, with the contact matrices in
   its mass term and eta updated from the solved flow (object particles are
   fixed velocities in every solve); the reactions on object particles are
   summed into a force, torque and (implicit contacts) 6x6 damping per body;
7. x += dt v_new, T += dt dT/dt; particles beyond a walled face are put back
   (counted); bodies are integrated and their particles placed.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass

import numpy as np

from . import model as _model
from .physics import integrator_symplectic_euler as integ
from .physics.neighbours_grid import NeighbourGrid, permute_rows
from .physics.sph_kernels_mueller2003 import pair_gradients
from .physics.pressure_mueller2003 import density_summation, equation_of_state, pressure_gravity_acceleration
from .physics.viscosity_herschel_bulkley import (
    ImplicitViscosity,
    stress_divergence_acceleration,
    velocity_gradient,
    viscous_stress,
)
from .physics.coupling_bell2005 import coupling_forces
from .physics.contact_implicit_bell2005 import implicit_contact_reaction, implicit_contact_velocity
from .physics.pressure_implicit_euler import ImplicitPressure, gravity_acceleration
from .physics.sintering_takahashi import sintering_acceleration, sintering_activity
from .physics.heat_conduction_convection import air_temperature, heat_rate, integrate_temperature
from .physics.walls_bell2005 import project_into_box, wall_contact_acceleration, wall_density
from .scene import Scene, load_scene


class SimulationError(RuntimeError):
    """The run became unstable (NaN, time step below dt_min); the message says why."""


@dataclass
class StepStats:
    """Counters accumulated over a run."""

    steps: int = 0
    dt_min: float = math.inf
    dt_max: float = 0.0
    dt_sum: float = 0.0
    cg_iterations: int = 0
    cg_iterations_max: int = 0
    cg_unconverged: int = 0
    eta_updates: int = 0
    pressure_iterations: int = 0
    pressure_iterations_max: int = 0
    pressure_unconverged: int = 0
    wall_corrections: int = 0
    limiter_counts: dict | None = None

    def add_dt(self, dt: float, limiter: str):
        self.steps += 1
        self.dt_min = min(self.dt_min, dt)
        self.dt_max = max(self.dt_max, dt)
        self.dt_sum += dt
        if self.limiter_counts is None:
            self.limiter_counts = {}
        self.limiter_counts[limiter] = self.limiter_counts.get(limiter, 0) + 1


class Simulation:
    """A running simulation of a scene.

    >>> sim = Simulation(load_scene("snow-block"))
    >>> sim.step()            # one adaptive time step; returns dt [s]
    >>> sim.advance(0.1)      # steps until 0.1 s more of simulated time
    """

    def __init__(self, scene: Scene | str):
        if not isinstance(scene, Scene):
            scene = load_scene(scene)
        self.scene = scene
        self.metrics = None  # the AdhesionMetrics of the last run()
        self.model, self.state = _model.build(scene)
        md, st = self.model, self.state
        n, dt = st.n, md.dtype
        if md.implicit_pressure:
            st.permuted = st.permuted + ("p",)  # the last step's pressure is the next solve's warm start
        # with eta updates in the implicit solve, the eta it left (that of the solved velocity, which is
        # the next step's start velocity) is the next step's lagged eta: one velocity-gradient pass and
        # yield-law evaluation less per step
        self._carry_eta = md.implicit_viscosity and md.viscosity_enabled and md.eta_updates > 0
        self._eta_current = False  # st.eta holds the eta of st.v (set by a solve that updated eta)
        if self._carry_eta:
            st.permuted = st.permuted + ("eta",)
        self.grid = NeighbourGrid(md.lo, md.hi, md.h, n, dt)
        self._scratch = {name: np.empty_like(getattr(st, name)) for name in st.permuted}
        self._gradv = np.zeros((n, 9), dtype=dt)
        self._tau = np.zeros((n, 6), dtype=dt)
        self._a_visc = np.zeros((n, 3), dtype=dt)
        self._v_star = np.zeros((n, 3), dtype=dt)
        self._flags = np.zeros(n, dtype=np.int8)
        self._grad_w = np.zeros((self.grid.nbr.shape[0], 3), dtype=dt)
        self._force_obj = np.zeros((n, 3), dtype=dt)
        self._grad_w_visc = np.zeros((0, 3), dtype=dt)
        self._f_body = np.zeros((n, 3), dtype=dt)
        self._implicit = ImplicitViscosity(n, dt, md.cg_tolerance, md.cg_max_iterations) if md.implicit_viscosity else None
        self._pressure = (ImplicitPressure(n, dt, md.pressure_tolerance, md.pressure_min_iterations,
                                           md.pressure_max_iterations) if md.implicit_pressure else None)
        self._vmax_amax = (0.0, 0.0)
        self._acc_c = np.zeros((n, 3), dtype=dt) if md.implicit_contact else None  # explicit contact accelerations
        self._v0 = np.zeros((n, 3), dtype=dt) if md.implicit_contact else None  # start-of-step velocities
        self._v_c = np.zeros((n, 3), dtype=dt) if md.implicit_contact else None  # after the contacts
        self._damp = np.zeros((n, 6), dtype=dt) if md.implicit_contact else None  # contact damping on objects
        self._amat = np.zeros((n, 6), dtype=dt) if md.implicit_contact else None  # contact matrices
        self._minv = np.zeros((n, 6), dtype=dt) if md.implicit_contact else None  # contact mobility (unused
        # without the implicit pressure, which has its own)
        self.stats = StepStats()
        self.last_limiter = ""

    def _update_eta(self, gradv, eta):
        """eta from a velocity gradient (the scene's yield model); 0 on object particles."""
        md, st = self.model, self.state
        md.eta_kernel(gradv, md.mu, md.flow_index, md.yield_stress, md.regularisation, md.eta_max, eta)
        if md.has_bodies:
            integ.zero_on_objects(eta, st.body)

    # ------------------------------------------------------------------
    def _reorder(self):
        """Permute every per-particle array into cell order (swaps buffers)."""
        st = self.state
        perm = self.grid.sort(st.x)
        for name in st.permuted:
            src, dst = getattr(st, name), self._scratch[name]
            permute_rows(src, perm, dst)
            setattr(st, name, dst)
            self._scratch[name] = src

    def _forces(self):
        """Density, pressure, walls, sintering, coupling, heat rates and viscosity at the current
        state (particles must be in cell order, see ``_reorder``).  Returns the neighbour list and
        the pair gradients the viscosity uses (snow-object pairs masked when there are bodies)."""
        md, st = self.model, self.state
        nbr_start, nbr = self.grid.build(st.x)
        density_summation(st.x, st.m, nbr_start, nbr, md.h * md.h, md.poly6_coef, st.rho)
        wall_density(st.x, md.lo, md.hi, md.walled, md.h, md.spacing, md.wall_plane_coef, md.wall_edge_coef,
                     md.rho0, st.rho)
        if not md.implicit_pressure:
            equation_of_state(st.rho, md.rho0, md.stiffness, md.clamp_negative, st.p)
        if self._grad_w.shape[0] < nbr.shape[0]:
            self._grad_w = np.zeros((nbr.shape[0], 3), dtype=md.dtype)
        grad_w = self._grad_w
        split = md.viscosity_enabled and md.has_bodies  # viscosity sees no snow-object pairs
        if split and self._grad_w_visc.shape[0] < grad_w.shape[0]:
            self._grad_w_visc = np.zeros_like(grad_w)
        pair_gradients(st.x, st.m, st.rho, st.body, nbr_start, nbr, md.h, md.grad_coef, split, grad_w,
                       self._grad_w_visc)
        if md.implicit_pressure:
            gravity_acceleration(md.gravity, st.acc)  # the pressure comes from the solve in step()
        else:
            pressure_gravity_acceleration(st.rho, st.p, nbr_start, nbr, grad_w, md.pressure_scale, md.gravity,
                                          st.acc)
        if md.sintering_enabled:
            sintering_activity(st.T, md.sintering_cold, md.sintering_warm, st.theta)
            sintering_acceleration(st.x, st.m, st.rho, st.theta, st.q_sint, st.body, nbr_start, nbr, md.h * md.h,
                                   md.poly6_coef, md.spacing, md.sintering_reach, st.acc)
        acc_c = st.acc
        if md.implicit_contact:  # contacts into their own array (integrated in step()); the force limit skips them
            self._vmax_amax = integ.max_speed_and_acceleration(st.v, st.acc)
            acc_c = self._acc_c
            acc_c[:] = 0.0
        wall_contact_acceleration(st.x, st.v, st.m, md.lo, md.hi, md.walled, md.radius, md.wall_k_r,
                                  md.wall_zeta, md.wall_friction, md.wall_zeta_t, acc_c)
        if md.has_bodies:
            coupling_forces(st.x, st.v, st.m, st.body, st.friction, nbr_start, nbr, md.radius, md.wall_k_r,
                            md.wall_zeta, md.wall_zeta_t, acc_c, self._force_obj)
        if md.heat_enabled:
            t_air = air_temperature(md.air_temperature_curve, md.air_temperature, st.time)
            heat_rate(st.x, st.m, st.rho, st.T, st.k_cond, nbr_start, nbr, md.heat_radius, md.heat_lap_coef,
                      md.rho0, md.exposure_flat, md.exposure_lone, md.convection_rate, t_air, st.exposure, st.dTdt)
        grad_v = self._grad_w_visc if split else grad_w
        if md.viscosity_enabled and not (self._carry_eta and self._eta_current):
            velocity_gradient(st.v, nbr_start, nbr, grad_v, self._gradv)
            md.eta_kernel(self._gradv, md.mu, md.flow_index, md.yield_stress, md.regularisation, md.eta_max, st.eta)
            if md.has_bodies:
                integ.zero_on_objects(st.eta, st.body)  # bodies carry no viscous stress
            if self._implicit is None:
                viscous_stress(self._gradv, st.eta, self._tau)
                stress_divergence_acceleration(st.rho, self._tau, nbr_start, nbr, grad_v, self._a_visc)
                integ.add_into(st.acc, self._a_visc)
        if not md.implicit_contact:
            self._vmax_amax = integ.max_speed_and_acceleration(st.v, st.acc)
        return nbr_start, nbr, grad_v

    def _time_step(self, t_limit: float) -> tuple[float, str]:
        """Largest stable dt (and which limit set it), clipped to reach t_limit."""
        md, st = self.model, self.state
        vmax, amax = self._vmax_amax
        if not (math.isfinite(vmax) and math.isfinite(amax)):
            raise SimulationError(f"non-finite velocity or acceleration at t = {st.time:.6g} s "
                                  f"(step {st.steps}): the run blew up")
        limits = {
            "dt_max": md.dt_max,
            "force": md.force_factor * math.sqrt(md.h / amax) if amax > 0 else math.inf,
        }
        if md.implicit_pressure:  # a particle moves at most cfl spacings per step; sound crosses a few h
            limits["cfl"] = md.cfl * md.spacing / vmax if vmax > 0 else math.inf
            limits["acoustic"] = md.implicit_courant * md.h / md.sound_speed
        else:
            limits["cfl"] = md.cfl * md.h / (md.sound_speed + vmax)
        if not md.implicit_contact:
            limits["contact"] = md.contact_factor * math.sqrt(md.mass / md.wall_k_r)
        if md.viscosity_enabled and self._implicit is None:
            limits["viscosity"] = md.viscous_factor * md.h * md.h * integ.min_ratio(st.rho, st.eta)
        if md.heat_enabled:
            rate = md.k_cond_max / (md.heat_radius**2) * 20.0 + md.convection_rate
            limits["heat"] = 0.5 / rate if rate > 0 else math.inf
        limiter = min(limits, key=limits.get)
        dt = limits[limiter]
        if dt < md.dt_min:
            raise SimulationError(
                f"required time step {dt:.3g} s (limited by {limiter}; |v|max = {vmax:.3g} m/s, "
                f"|a|max = {amax:.3g} m/s^2) is below simulation.dt_min = {md.dt_min:.3g} s at "
                f"t = {st.time:.6g} s: the run is unstable (lower the stiffness or the velocities, "
                f"or lower dt_min if this is intended)")
        remaining = t_limit - st.time
        if remaining < dt * 1.000001:
            dt, limiter = remaining, "frame"
        elif math.isfinite(remaining):
            # equal steps to t_limit (a frame time) instead of full steps and a short remainder: an
            # abrupt change of dt (1.5 -> 0.83 -> 1.5 ms at 60 fps) set the implicit solves back by
            # 10-20 CG iterations and 3-5 pressure sweeps each time, 60 % more CG work in a framed
            # heat-drop run (docs/performance.md, "Frame times and the time step")
            dt = remaining / math.ceil(remaining / (dt * 1.000001))
        return dt, limiter

    def step(self, t_limit: float = math.inf) -> float:
        """Advance one adaptive time step (not past ``t_limit``); returns dt [s]."""
        md, st = self.model, self.state
        self._reorder()
        nbr_start, nbr, grad_v = self._forces()
        dt, limiter = self._time_step(t_limit)
        if md.implicit_contact:
            self._v0[:] = st.v
        integ.kick(st.v, st.acc, dt, self._v_star)  # explicit forces (without the implicit ones below)
        if md.implicit_contact:  # first, so that the solves below see each contact's matrix
            minv = self._pressure.minv if self._pressure is not None else self._minv
            implicit_contact_velocity(st.x, self._v0, self._v_star, st.m, st.body, st.friction, nbr_start, nbr,
                                      md.radius, md.wall_k_r, md.wall_zeta, md.wall_zeta_t, md.lo, md.hi, md.walled,
                                      md.wall_friction, self._acc_c, dt, self._v_c, self._amat, minv)
            self._v_star, self._v_c = self._v_c, self._v_star
        if self._pressure is not None:  # before the viscosity, as the explicit pressure (in the kick) is
            it = self._pressure.solve(st.rho, st.m, self._v_star, st.body, nbr_start, nbr, self._grad_w, md.rho0,
                                      md.stiffness, md.pressure_scale, md.clamp_negative, dt, st.p)
            integ.add_into(st.acc, self._pressure.a_p)  # the full acceleration (object rows: force on the body)
            self.stats.pressure_iterations += it
            self.stats.pressure_iterations_max = max(self.stats.pressure_iterations_max, it)
            self.stats.pressure_unconverged += 0 if self._pressure.last_converged else 1
        if self._implicit is not None and md.viscosity_enabled:
            it = self._implicit.solve(st.m, st.rho, st.eta, nbr_start, nbr, grad_v, dt, self._v_star, st.v,
                                      st.body, st.a_visc if md.cg_warm_start else None,
                                      self._amat if md.implicit_contact else None, self._update_eta,
                                      md.eta_updates)
            self.stats.eta_updates += self._implicit.last_eta_updates
            self._eta_current = self._implicit.last_eta_updates > 0
            self.stats.cg_iterations += it
            self.stats.cg_iterations_max = max(self.stats.cg_iterations_max, it)
            self.stats.cg_unconverged += 0 if self._implicit.last_converged else 1
        else:
            st.v[:] = self._v_star
        if md.implicit_contact:
            if md.has_bodies:  # the opposite of the contact forces the snow received, at its end-of-step velocity
                implicit_contact_reaction(st.x, self._v0, st.v, st.m, st.body, st.friction, nbr_start, nbr,
                                          md.radius, md.wall_k_r, md.wall_zeta, md.wall_zeta_t, dt, self._force_obj,
                                          self._damp)
            integ.add_into(st.acc, self._acc_c)
        if md.has_bodies:
            integ.object_particle_forces(st.m, st.acc, md.gravity, st.body, self._force_obj, self._f_body)
            st.bodies.accumulate(st.x, st.body, self._f_body, self._damp)
        integ.drift(st.x, st.v, dt)
        project_into_box(st.x, st.v, md.lo, md.hi, md.walled, self._flags)
        self.stats.wall_corrections += int(self._flags.sum())
        if md.heat_enabled:
            integrate_temperature(st.T, st.dTdt, dt)
        if md.has_bodies:
            st.bodies.advance(dt, st.time, md.gravity)
            st.bodies.set_particles(st.body, st.r_local, st.x, st.v)
        st.time += dt
        st.steps += 1
        self.stats.add_dt(dt, limiter)
        self.last_limiter = limiter
        return dt

    def advance(self, duration: float) -> int:
        """Step until ``duration`` more simulated seconds have passed; returns steps taken."""
        t_end = self.state.time + duration
        k = 0
        while self.state.time < t_end - 1e-12 * max(1.0, t_end):
            self.step(t_end)
            k += 1
        self.state.time = t_end if k else self.state.time
        return k

    def run(self, out: str | None = None, progress: bool = True, duration: float | None = None,
            fps: float | None = None, overwrite: bool = False) -> dict:
        """Run to the scene's duration writing frames to ``out`` (if given).

        Returns the summary dict (also written to ``out/summary.json``).
        Raises SimulationError if the run blows up; frames written so far and
        a summary with ``status = "failed"`` are kept.
        """
        from .metrics import AdhesionMetrics
        from .output import OutputWriteError, RunWriter
        from .progress import Progress

        duration = self.model.duration if duration is None else duration
        fps = self.model.fps if fps is None else fps
        n_frames = int(math.floor(duration * fps + 1e-9))
        writer = RunWriter(out, self, overwrite=overwrite) if out else None
        metrics = AdhesionMetrics(self.model, list(self.state.bodies.names),
                                  self.scene.config["metrics"]["velocity_tolerance"])
        self.metrics = metrics
        bar = Progress(n_frames, enabled=progress)
        t0 = _time.perf_counter()
        status, reason = "completed", ""
        frames_written = 0
        steps0 = self.stats.steps
        try:
            row = metrics.measure(self.state, 0)
            if writer:
                writer.write_frame(0, self.state)
                writer.write_metrics(metrics.columns(), row)
                frames_written = 1
            for k in range(1, n_frames + 1):
                if k / fps > self.state.time:
                    self.advance(k / fps - self.state.time)
                row = metrics.measure(self.state, k)
                if writer:
                    writer.write_frame(k, self.state)
                    writer.write_metrics(metrics.columns(), row)
                    frames_written += 1
                elapsed = _time.perf_counter() - t0
                bar.update(k, self.state.time, (self.stats.steps - steps0) / max(elapsed, 1e-9), elapsed)
            # a last partial frame interval (duration not a multiple of 1/fps)
            if self.state.time < duration - 1e-12 * max(1.0, duration):
                self.advance(duration - self.state.time)
        except SimulationError as e:
            status, reason = "failed", str(e)
            raise
        except OutputWriteError as e:
            status, reason = "failed", f"{e}; the run stopped at t = {self.state.time:.6g} s"
            raise OutputWriteError(f"{reason}; the {frames_written} frames written before are complete") from None
        except KeyboardInterrupt:
            status, reason = "interrupted", "interrupted by the user"
            raise
        finally:
            bar.close()
            wall = _time.perf_counter() - t0
            summary = self.summary(wall, status, reason, frames_written, self.stats.steps - steps0)
            summary["adhesion"] = metrics.summary()
            if writer:
                try:
                    writer.write_summary(summary)
                except OutputWriteError:
                    if status == "completed":
                        raise  # else the run's own error (maybe the same full disk) is the one to report
        return summary

    def summary(self, wall_time: float, status: str = "completed", reason: str = "", frames: int = 0,
                steps: int | None = None) -> dict:
        """Counts, timings and statistics of the run so far (see docs/output-format.md)."""
        from .output import body_summary, field_stats

        st, s = self.state, self.stats
        steps = s.steps if steps is None else steps
        snow = int((st.material == _model.SNOW).sum())
        return {
            "status": status,
            "reason": reason,
            "scene": self.scene.name,
            "source": self.scene.source,
            "particles": {"total": st.n, "snow": snow, "object": st.n - snow},
            "frames": frames,
            "steps": steps,
            "simulated_time_s": st.time,
            "wall_time_s": wall_time,
            "steps_per_s": steps / wall_time if wall_time > 0 else None,
            "wall_s_per_simulated_s": wall_time / st.time if st.time > 0 else None,
            "dt_s": {"min": s.dt_min if s.steps else None, "max": s.dt_max if s.steps else None,
                     "mean": s.dt_sum / s.steps if s.steps else None},
            "dt_limiters": s.limiter_counts or {},
            "viscosity_solver": {
                "iterations_mean": s.cg_iterations / s.steps if s.steps else 0.0,
                "iterations_max": s.cg_iterations_max,
                "unconverged_steps": s.cg_unconverged,
                "eta_updates_mean": s.eta_updates / s.steps if s.steps else 0.0,
            },
            "pressure_solver": {
                "iterations_mean": s.pressure_iterations / s.steps if s.steps else 0.0,
                "iterations_max": s.pressure_iterations_max,
                "unconverged_steps": s.pressure_unconverged,
            },
            "wall_corrections": s.wall_corrections,
            "fields": field_stats(st),
            "bodies": body_summary(st),
        }
