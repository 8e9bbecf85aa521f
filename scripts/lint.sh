#!/usr/bin/env bash
# The lint/type gate, run by .ci/run before the tests (and, hook by hook, by
# .pre-commit-config.yaml): ruff, mypy on every package (configured in pyproject.toml), the
# import contracts (.importlinter). Tools pinned in requirements.txt; needs scripts/setup.sh.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
echo "lint: ruff check" >&2
.venv/bin/ruff check .
echo "lint: mypy (every package)" >&2
.venv/bin/mypy
echo "lint: import contracts" >&2
.venv/bin/lint-imports
