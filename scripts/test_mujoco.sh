#!/usr/bin/env bash
# Runs the MuJoCo cross-checks of `flexarm export mjcf` (python/tests/test_mjcf_mujoco.py):
# builds the release CLI unless FLEXARM_BIN names one, creates/uses the venv .venv-py with
# mujoco, numpy and pytest from PyPI, and runs pytest. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${FLEXARM_BIN:-}" ]; then
  cargo build --release --bin flexarm
  export FLEXARM_BIN="$PWD/target/release/flexarm"
fi
if [ ! -x .venv-py/bin/python ]; then
  python3 -m venv .venv-py
fi
.venv-py/bin/python -m pip install --quiet --upgrade mujoco numpy pytest
exec .venv-py/bin/python -m pytest -q python/tests/test_mjcf_mujoco.py "$@"
