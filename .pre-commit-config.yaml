# pre-commit install   (then ruff runs on every commit; the same check as .ci/run)
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.14.0
    hooks:
      - id: ruff
