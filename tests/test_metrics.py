"""Adhesion metrics on hand-built states whose answers are known by construction."""

from types import SimpleNamespace

import numpy as np
import pytest

from snowsim.metrics import AdhesionMetrics, MetricsParams
from snowsim.physics import OBJECT, SNOW

S = 0.01


def lattice(lo, n):
    g = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    return np.asarray(lo) + S * (g + 0.5)


def params(velocity_tolerance):
    return MetricsParams(spacing=S, bond_distance=1.5 * S, velocity_tolerance=velocity_tolerance, lo=np.zeros(3),
                         hi=np.array([0.2, 0.2, 0.3]), walled=np.array([1, 1, 1, 1, 1, 0], dtype=np.int8))


def state(parts, time=0.0):
    """parts: list of (positions, velocity (3,), body index or -1)."""
    x = np.concatenate([p for p, _, _ in parts])
    v = np.concatenate([np.broadcast_to(np.asarray(u, float), p.shape) for p, u, _ in parts])
    body = np.concatenate([np.full(len(p), b) for p, _, b in parts])
    m = np.full(len(x), 0.4e-3)
    T = np.linspace(-5.0, 1.0, len(x))
    phase = np.where(body < 0, SNOW, OBJECT).astype(np.int8)
    return SimpleNamespace(x=x, v=v, body=body, phase=phase, m=m, T=T, time=time)


PACK = lattice([0.0, 0.0, 0.0], (20, 20, 5))  # snow on the floor, top at z = 0.05


def test_classification_of_grounded_attached_scattered():
    shoe = lattice([0.05, 0.05, 0.15], (6, 4, 2))  # a plate 10 cm above the pack
    stuck = lattice([0.05, 0.05, 0.14], (3, 4, 1))  # 12 particles under the plate, moving with it
    sliding = lattice([0.09, 0.05, 0.14], (2, 2, 1))  # 4 under it but moving differently: not attached
    flying = lattice([0.15, 0.15, 0.2], (2, 2, 2))  # 8 in the air
    up = [0.0, 0.0, 0.5]
    met = AdhesionMetrics(params(0.1), ["plate"])
    met.measure(state([(PACK, [0, 0, 0], -1)]), 0)  # initial surface
    row = met.measure(state([(PACK, [0, 0, 0], -1), (shoe, up, 0), (stuck, up, -1),
                             (sliding, [0.0, 0.0, 0.2], -1), (flying, [1.0, 0, 0], -1)]), 1)
    m = 0.4e-3
    assert row["attached_count[plate]"] == 12 and row["attached_mass[plate]"] == pytest.approx(12 * m)
    assert row["scattered_count"] == 4 + 8
    assert row["grounded_mass"] == pytest.approx(len(PACK) * m)
    assert row["footprint_depth"] == 0.0 and row["footprint_volume"] == 0.0


def test_body_resting_on_snow_carries_nothing():
    """Snow touching a body that stands on the snowpack is the ground's, not the body's."""
    shoe = lattice([0.05, 0.05, 0.05], (6, 4, 2))
    met = AdhesionMetrics(params(0.1), ["plate"])
    row = met.measure(state([(PACK, [0, 0, 0], -1), (shoe, [0, 0, 0], 0)]), 0)
    assert row["attached_count[plate]"] == 0 and row["scattered_count"] == 0


def test_footprint_depth_volume_area():
    """Remove the top 3 layers of a 4 x 5 column patch: depth 3 s, volume 20 * 3 s * s^2, area 20 s^2."""
    met = AdhesionMetrics(params(0.1), [])
    met.measure(state([(PACK, [0, 0, 0], -1)]), 0)
    ij = np.floor(PACK[:, :2] / S).astype(int)
    hole = (ij[:, 0] >= 3) & (ij[:, 0] < 7) & (ij[:, 1] >= 10) & (ij[:, 1] < 15) & (PACK[:, 2] > 0.02)
    row = met.measure(state([(PACK[~hole], [0, 0, 0], -1)]), 1)
    assert row["footprint_depth"] == pytest.approx(3 * S)
    assert row["footprint_volume"] == pytest.approx(20 * 3 * S * S**2)
    assert row["footprint_area"] == pytest.approx(20 * S**2)


def test_half_layer_dips_are_not_footprint():
    """A surface lowered by less than s/2 (settling) is not counted."""
    met = AdhesionMetrics(params(0.1), [])
    met.measure(state([(PACK, [0, 0, 0], -1)]), 0)
    row = met.measure(state([(PACK - [0, 0, 0.4 * S], [0, 0, 0], -1)]), 1)
    assert row["footprint_volume"] == 0.0 and row["footprint_depth"] == pytest.approx(0.4 * S)


def test_temperatures_and_summary():
    met = AdhesionMetrics(params(0.1), ["a"])
    met.measure(state([(PACK, [0, 0, 0], -1)], time=0.0), 0)
    row = met.measure(state([(PACK, [0, 0, 0], -1)], time=0.5), 1)
    assert row["T_snow_min"] == pytest.approx(-5.0) and row["T_snow_max"] == pytest.approx(1.0)
    assert row["T_snow_mean"] == pytest.approx(-2.0)
    summ = met.summary()
    assert summ["final"]["time"] == 0.5 and summ["max_attached_mass"]["a"]["value"] == 0.0
