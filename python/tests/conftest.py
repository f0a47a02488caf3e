"""Shared paths: the repository root (scenarios/, urdf/) and the CLI binary the tests compare
against (built by scripts/test_python.sh: `cargo build --release --bin flexarm`)."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CLI = Path(os.environ.get("FLEXARM_CLI", ROOT / "target" / "release" / "flexarm"))
URDF = ROOT / "urdf" / "trlfj_appII.urdf"
SWARM = ROOT / "scenarios" / "trlfj_swarm.toml"


@pytest.fixture(scope="session")
def cli():
    """Runs the flexarm CLI in the repository root; returns the CompletedProcess."""
    if not CLI.exists():
        pytest.fail(f"{CLI}: the flexarm CLI is not built (cargo build --release --bin flexarm)")

    def run(*args, check=True):
        p = subprocess.run(
            [str(CLI), *map(str, args)], cwd=ROOT, capture_output=True, text=True
        )
        if check and p.returncode != 0:
            raise AssertionError(f"flexarm {' '.join(map(str, args))} failed:\n{p.stderr}")
        return p

    return run
