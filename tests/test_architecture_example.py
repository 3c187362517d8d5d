"""The worked example of docs/architecture.md ("How to add a force") runs as written.

The python block of that page defines an air-drag stage and inserts it with
``Simulation(scene, customize=...)``.  Reference: a particle falling from rest
under gravity g with linear drag c has v_z(t) = -(g / c)(1 - exp(-c t)); the
symplectic Euler step's error is first order, relative O(c dt) ~ 1e-3 here.
"""

import math
import re
from pathlib import Path

import pytest

DOC = Path(__file__).parents[1] / "docs" / "architecture.md"


def example():
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    assert len(code) == 1, "docs/architecture.md should hold one python example"
    ns = {"__name__": "architecture_example"}
    # the page's own code; Numba cannot cache a function defined by exec, so cache=True is dropped here
    exec(compile(code[0].replace("cache=True", "cache=False"), str(DOC), "exec"), ns)  # noqa: S102
    return ns


def test_drag_stage_gives_the_closed_form_terminal_approach(make_scene):
    ns = example()
    sc = make_scene({"simulation": {"precision": "float64"}, "heat": {"enabled": False},
                     "regions": [{"shape": "box", "min": [0.1, 0.1, 0.15], "max": [0.11, 0.11, 0.16]}]})
    t, g, c = 0.1, 9.81, 2.0
    sim = ns["run_with_drag"](sc, t)
    assert "air_drag" in [s.name for s in sim.stages]
    vz = float(sim.state.v[0, 2])
    dt = sim.stats.dt_sum / sim.stats.steps
    assert vz == pytest.approx(-(g / c) * (1.0 - math.exp(-c * t)), rel=2 * c * dt + 1e-6)
    free_fall = -g * t
    assert abs(vz - free_fall) > 0.05  # the drag acted (free fall would be 10 % faster)
