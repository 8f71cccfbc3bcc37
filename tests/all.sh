#!/usr/bin/env bash
# The whole test suite, Rust and Python: the README's test command, and .ci/run's.
# Arguments go to `cargo test` (e.g. --no-fail-fast). MEMAS_SKIP_RUST=1 runs only the Python part.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "${MEMAS_SKIP_RUST:-}" != 1 ]; then
  # the Python package's native module links libpython: it is tested from Python below
  cargo test --workspace --exclude memas-python "$@"
fi
# The Python package (python/): built by maturin and installed into a virtual environment of
# its own (kept in target/py-venv), with the versions of python/constraints.txt.
venv=target/py-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
export PIP_DISABLE_PIP_VERSION_CHECK=1
# the dev profile, as the Rust suite's: its build is reused (`pip install ./python` alone makes
# a release build)
MATURIN_PEP517_ARGS="--profile dev" "$venv/bin/pip" install -q -c python/constraints.txt "./python[test]"
# the `memas` command and the process binaries it starts, which the tests run beside the package
cargo build -q
MEMAS_BIN="$PWD/target/debug/memas" "$venv/bin/pytest" -q python/tests
