# The same checks as .ci/run's lint/type gate (scripts/lint.sh), as local hooks with the
# project's pinned tools in .venv (run `bash scripts/setup.sh` first). Enable with
# `.venv/bin/pre-commit install`; run on everything with `.venv/bin/pre-commit run -a`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: mypy
        name: mypy (every package, as configured in pyproject.toml)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: import-contracts
        name: import contracts (.importlinter)
        entry: .venv/bin/lint-imports
        language: system
        files: '(\.py|^\.importlinter)$'
        pass_filenames: false
