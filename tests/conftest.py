"""Fixtures shared by the test modules (the helpers themselves are in ``helpers``)."""

import pytest
from helpers import scene


@pytest.fixture
def make_scene():
    return scene
