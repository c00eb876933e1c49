# The gates of `make lint`, run on commit with the project's own virtual
# environment (`make test` or `make lint` creates it): no hook is downloaded.
#   .venv/bin/pre-commit install        # once
#   .venv/bin/pre-commit run --all-files
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types_or: [python, pyi]
        files: ^(src|tests|benchmarks)/
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types_or: [python, pyi]
        files: ^(src|tests|benchmarks)/
      - id: mypy
        name: mypy (src, as configured in pyproject.toml)
        entry: .venv/bin/python -m mypy
        language: system
        types_or: [python, pyi]
        files: ^src/
        pass_filenames: false
