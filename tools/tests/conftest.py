"""Shared fixtures: the tools package on sys.path, synthetic datasets, the real vmsr binary."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[1]
REPO = TOOLS.parent
sys.path.insert(0, str(TOOLS))
sys.path.insert(0, str(TOOLS / "tests"))

from synth import write_dataset  # noqa: E402


@pytest.fixture(scope="session")
def vmsr_binary() -> Path:
    """target/release/vmsr, built with cargo if needed; skipped only when cargo is absent."""
    binary = REPO / "target" / "release" / "vmsr"
    if shutil.which("cargo") is None:
        if binary.is_file():
            return binary
        pytest.skip("cargo is not installed and target/release/vmsr does not exist: cannot run the Rust side")
    subprocess.run(["cargo", "build", "--release", "--quiet", "--manifest-path", str(REPO / "Cargo.toml")], check=True)
    return binary


@pytest.fixture
def interact_small(tmp_path) -> Path:
    return write_dataset(tmp_path / "interact", kind="interact", shards=(3, 2), steps=6, h=24, w=32, seed=1)


@pytest.fixture
def walks_small(tmp_path) -> Path:
    return write_dataset(tmp_path / "walks", kind="walks", shards=(4, 3), steps=20, h=24, w=32, seed=2)
