"""Shared helpers: small scenes built in code."""

import copy

import pytest

import snowsim

BASE = {
    "name": "test",
    "simulation": {"duration": 0.1, "fps": 20},
    "domain": {"min": [0.0, 0.0, 0.0], "max": [0.2, 0.2, 0.2]},
    "snow": {"density": 400.0, "spacing": 0.01},
    "regions": [{"shape": "box", "min": [0.05, 0.05, 0.0], "max": [0.15, 0.15, 0.1]}],
}


def deep_merge(base, over):
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def scene(over=None, base=BASE):
    """A validated Scene from BASE with ``over`` merged in."""
    cfg = deep_merge(base, over or {})
    return snowsim.Scene(snowsim.scene.validate(cfg, "<test>"), "<test>")


@pytest.fixture
def make_scene():
    return scene
