# pre-commit hooks: the same checks as CI (.ci/run), run from the project's own venv
# (`pip install -e ".[dev]"`, then `pre-commit install`). Local hooks: no hook repositories to fetch.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: python -m ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format --check
        entry: python -m ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (physics modules, configured in pyproject.toml)
        entry: python -m mypy
        language: system
        pass_filenames: false
        types: [python]
