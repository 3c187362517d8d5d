"""snowsim: SPH snow with Herschel-Bulkley viscosity, after Takahashi & Fujishiro.

Python API::

    import snowsim
    scene = snowsim.load_scene("snow-block")       # a built-in name or a TOML path
    sim = snowsim.Simulation(scene)
    sim.step()                                     # one adaptive time step
    summary = sim.run(out="out/block")             # frames + summary.json
    rows = snowsim.sweep("stomp", {"snow.temperature": "-20:0:6"}, out="out/sweep")  # on Dask
"""

__version__ = "0.1.0"

from . import threads as _threads  # noqa: E402

_threads.configure_at_import()  # Numba's threading layer chosen before any parallel kernel runs

from .scene import Scene, SceneError, builtin_scenes, load_scene, parse_scene  # noqa: E402
from .simulation import Simulation, SimulationError  # noqa: E402
from .sweeps import SweepError, sweep  # noqa: E402

__all__ = ["Scene", "SceneError", "Simulation", "SimulationError", "SweepError", "builtin_scenes", "load_scene",
           "parse_scene", "sweep", "__version__"]
