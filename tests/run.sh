#!/usr/bin/env bash
# The project's test command: installs the official Python clients that the end-to-end tests
# drive (eclipse-zenoh, rerun-sdk), turns off rerun's usage analytics, and runs every test of
# the workspace in the one build profile the project uses (release).
set -euo pipefail
cd "$(dirname "$0")/.."

python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore -r tests/python/requirements.txt
# rerun-sdk's CLI collects usage analytics unless it is told not to.
python3 -m rerun analytics disable >/dev/null

cargo test --release --workspace "$@"
