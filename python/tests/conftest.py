"""Fixtures: the `memas` command (built by cargo with its process binaries when MEMAS_BIN does
not name one) and a small pre-trained predator set made with it."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def memas_bin() -> str:
    b = os.environ.get("MEMAS_BIN")
    if b:
        return b
    # the command and the process binaries it starts (world, navigator, predator)
    subprocess.run(["cargo", "build", "--quiet"], cwd=ROOT, check=True)
    return str(ROOT / "target" / "debug" / "memas")


def run(cmd, **kw) -> subprocess.CompletedProcess:
    """Run a command; on failure the assertion shows its standard error."""
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    assert p.returncode == 0, f"{cmd}: exit {p.returncode}\n{p.stderr}"
    return p


@pytest.fixture(scope="session")
def predator_set(memas_bin, tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("predators") / "set"
    run(
        [memas_bin, "train-predators", "--missions", "30", "--record-missions", "5",
         "--in-process", "--out", str(out)]
    )
    return str(out)
