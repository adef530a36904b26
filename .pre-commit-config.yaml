# pre-commit (https://pre-commit.com): `pre-commit install` once, then ruff lints and formats what
# each commit changes, as .ci/run checks the whole tree. The rev is the ruff of requirements.lock.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.8
    hooks:
      - id: ruff-check
        args: [--fix]
      - id: ruff-format
