"""The solver: a simulation is a state and the ordered stages of its step.

``Simulation(scene)`` builds the model (parameters by family, ``model``), the
stage list the scene chose (``stages.build``, paper §2.6), and the state with
every field those stages declare.  ``step`` runs the stages in order; nothing
in it depends on the scene.  The run loop (frames, metrics, summary) is
``runner``.
"""

from __future__ import annotations

import math

from . import model as _model
from . import stages as _stages
from . import threads as _threads
from .scene import Scene, load_scene
from .stages import SimulationError, StepData, StepStats
from .state import CORE_FIELDS, State, merge_specs

__all__ = ["Simulation", "SimulationError"]


class Simulation:
    """A running simulation of a scene.

    >>> sim = Simulation(load_scene("snow-block"))
    >>> sim.step()            # one adaptive time step; returns dt [s]
    >>> sim.advance(0.1)      # steps until 0.1 s more of simulated time

    scene: the validated scene; model: its parameters (``model.Model``); stages: the step's
    stages in order; state: the particle state (``state.State``); stats: counters of the steps
    taken (``stages.StepStats``); last_limiter: the limit that set the last step's dt.
    """

    def __init__(self, scene: Scene | str, customize=None):
        """customize: optional ``f(model, stages) -> stages``, given the model and the stage list the
        scene chose, returning the list to run (a stage of your own inserted, docs/architecture.md)."""
        _threads.apply_pending()  # $SNOWSIM_THREADS, read at import
        if not isinstance(scene, Scene):
            scene = load_scene(scene)
        self.scene = scene
        self.model, initial, bodies = _model.build(scene)
        self.stages = _stages.build(self.model)
        if customize is not None:
            self.stages = list(customize(self.model, list(self.stages)))
        specs = merge_specs([*CORE_FIELDS, *(f for s in self.stages for f in s.fields)])
        n, real = len(initial["x"]), self.model.sph.real
        self.state = State.allocate(specs, n, real, initial, bodies)
        for s in self.stages:
            s.allocate(n, real)
        self._time_step = next(k for k, s in enumerate(self.stages) if isinstance(s, _stages.TimeStep))
        self.stages[self._time_step].bind(self.stages)  # every stage's limit bounds the step
        self.stats = StepStats()
        self._data = StepData(self.stats)
        self.last_limiter = ""
        self.metrics = None  # the AdhesionMetrics of the last run()

    def step(self, t_limit: float = math.inf) -> float:
        """Advance one adaptive time step (not past ``t_limit``, which must lie after the current
        time: ValueError otherwise, before anything is touched); returns dt [s]."""
        state, data = self.state, self._data
        if not t_limit > state.time:  # a limit at or before now would make dt <= 0 (or NaN)
            raise ValueError(f"step(t_limit={t_limit!r}): the limit must be after the current time "
                             f"t = {state.time!r} s")
        data.begin(t_limit)
        for stage in self.stages:
            stage.apply(state, data)
        state.time += data.dt
        state.steps += 1
        state.last_dt = data.dt  # what simulation.max_step_growth bounds the next step by
        self.stats.add_dt(data.dt, data.limiter)
        self.last_limiter = data.limiter
        return data.dt

    def stage(self, name: str):
        """The stage of this name (``stages.*.name``); KeyError if the scene did not choose it."""
        for s in self.stages:
            if s.name == name:
                return s
        raise KeyError(f"no stage {name!r} in this simulation: {[s.name for s in self.stages]}")

    def evaluate(self, t_limit: float = math.inf, time_step: bool = True) -> StepData:
        """Run the stages of a step up to and including the time step, without advancing: the particles
        sorted, the neighbour list, every start-of-step force (``state.acc``, ``rho``, ``p``, ``eta``,
        rates) and the dt a step would take.  Returns the step's ``StepData`` (valid until the next
        call); for analysis and tests.  A following ``step`` starts from the same state.  With
        ``time_step=False`` the stages stop before the time step (which raises SimulationError
        when the state is unstable)."""
        state, data = self.state, self._data
        data.begin(t_limit)
        for stage in self.stages[:self._time_step + int(time_step)]:
            stage.apply(state, data)
        return data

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
            fps: float | None = None, overwrite: bool = False, checkpoint_every: int = 10,
            resume: bool = False, on_frame=None, frames: bool = True) -> dict:
        """Run to the scene's duration writing frames (and checkpoints) to ``out`` (if given), or
        continue the run there (``resume``): ``runner.run``."""
        from .runner import run

        return run(self, out=out, progress=progress, duration=duration, fps=fps, overwrite=overwrite,
                   checkpoint_every=checkpoint_every, resume=resume, on_frame=on_frame, frames=frames)

    def summary(self, wall_time: float, status: str = "completed", reason: str = "", frames: int = 0,
                steps: int | None = None) -> dict:
        """Counts, timings and statistics of the run so far: ``runner.summary``."""
        from .runner import summary

        return summary(self, wall_time, status, reason, frames, steps)
