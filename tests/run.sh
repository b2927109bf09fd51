#!/usr/bin/env bash
# The project's test command (the README's second command; .ci/run calls it).
#
# 1. tests/setup.sh installs what the tests drive, where the machine lets it: the Debian
#    packages (as root), the browser driver, the official Python clients (eclipse-zenoh,
#    rerun-sdk), and turns off rerun's usage analytics.
# 2. Every test of the workspace, in the one build profile the project uses (release).
#    `--no-fail-fast`: one failing test binary does not keep the others from running, so a
#    run always reports every failure.
set -euo pipefail
cd "$(dirname "$0")/.."

bash tests/setup.sh
cargo test --release --workspace --no-fail-fast "$@"
