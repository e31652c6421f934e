import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# Small views where the point is not the full picture: the tests stay fast.
SMALL = {"image_height": 32, "image_width": 80}


@pytest.fixture(scope="session")
def trace_bin():
    """The Rust trace example, built once (release, the world crate only)."""
    subprocess.run(["cargo", "build", "-q", "-p", "world", "--release", "--example", "trace"], cwd=ROOT, check=True)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / "examples" / "trace"
