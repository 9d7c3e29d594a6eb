# pre-commit hooks: the same checks as .ci/run (ruff, ruff format, mypy).
# Local hooks that use the project's venv (.venv, made as in the README), so they check
# with exactly the tool versions and mypy settings that CI uses:
#   .venv/bin/pip install -e ".[dev]" && .venv/bin/pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (strict on the maths layers)
        # the whole package, as configured in pyproject.toml, whatever files changed
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types_or: [python, pyi, toml]
