"""The checked-in JSON schema and docs match the format table; built-ins validate."""

import json
import tomllib
from importlib import resources
from pathlib import Path

import jsonschema
import pytest

from snowsim import builtin_scenes, load_scene, schema

ROOT = Path(__file__).resolve().parents[1]


def test_checked_in_schema_is_current():
    shipped = json.loads(resources.files("snowsim").joinpath("scene.schema.json").read_text())
    assert shipped == schema.json_schema(), "regenerate: snowsim schema > src/snowsim/scene.schema.json"


def test_docs_reference_is_current():
    text = (ROOT / "docs" / "scene-format.md").read_text()
    assert schema.markdown_reference() in text, "regenerate the table: snowsim schema --markdown"


@pytest.mark.parametrize("name", sorted(builtin_scenes()))
def test_builtin_scenes_match_json_schema(name):
    raw = tomllib.loads(resources.files("snowsim.scenes").joinpath(name + ".toml").read_text())
    jsonschema.validate(raw, schema.json_schema())
    resolved = load_scene(name).config
    jsonschema.validate(resolved, schema.json_schema())


def test_json_schema_rejects_what_validation_rejects():
    bad = {"domain": {"min": [0, 0, 0], "max": [1, 1, 1]}, "regions": [{"shape": "box", "min": [0, 0, 0],
                                                                         "max": [1, 1, 1]}], "snow": {"density": -1}}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema.json_schema())
