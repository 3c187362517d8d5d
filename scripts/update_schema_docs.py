"""Regenerate src/snowsim/scene.schema.json and the reference table of docs/scene-format.md
from src/snowsim/schema.py (tests/test_schema.py checks both are current).

usage: python scripts/update_schema_docs.py
"""

import json
from pathlib import Path

from snowsim import schema

ROOT = Path(__file__).resolve().parents[1]
MARK = "a test keeps it current.\n\n"

(ROOT / "src/snowsim/scene.schema.json").write_text(json.dumps(schema.json_schema(), indent=2) + "\n")
doc = ROOT / "docs/scene-format.md"
head = doc.read_text().split(MARK)[0]
doc.write_text(head + MARK + schema.markdown_reference() + "\n")
print("updated", doc, "and scene.schema.json")
