#!/usr/bin/env bash
# Installs what the test suite drives, where this machine lets it, and says what it could not.
# Run by tests/run.sh (the README's test command) before the tests; safe to run again: it only
# installs what is missing.
#
# - Debian packages (as root only): gcc-arm-none-eabi (the firmware's Cortex-M3 cross-compile),
#   qemu-system-arm (the emulated firmware feeding the real bridge), openssl (the TLS test
#   certificates), chromium (the web viewer in a real browser), iproute2 (ip, tc: the two-host
#   test's namespaces), socat (pseudo-terminal pairs), and nodejs + npm where there is no npm.
# - The browser test's driver: playwright-core, pinned in tests/browser/package-lock.json; it
#   drives Debian's chromium and never downloads a browser of its own.
# - The official Python clients the tests drive (tests/python/requirements.txt), then
#   `rerun analytics disable`.
#
# Not root, or no network: nothing is installed, and each test that needs a missing tool skips
# with a message that names it (cpe_tests::env::require).
set -euo pipefail
cd "$(dirname "$0")/.."

say() { echo "tests/setup.sh: $*" >&2; }

# --- Debian packages -------------------------------------------------------------------------
# package:program pairs; a package is wanted when its program is not on the PATH.
wanted=()
for pair in gcc-arm-none-eabi:arm-none-eabi-gcc qemu-system-arm:qemu-system-arm \
            openssl:openssl chromium:chromium iproute2:tc socat:socat; do
  command -v "${pair#*:}" >/dev/null 2>&1 || wanted+=("${pair%%:*}")
done
# The machine's own node (NodeSource's nodejs, which carries npm) conflicts with Debian's npm:
# Debian's pair only where there is no npm at all.
command -v npm >/dev/null 2>&1 || wanted+=(nodejs npm)
if [ ${#wanted[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    say "installing ${wanted[*]}"
    export DEBIAN_FRONTEND=noninteractive
    if ! { apt-get update -qq && apt-get install -y -qq --no-install-recommends "${wanted[@]}" >/dev/null; }; then
      say "apt-get could not install ${wanted[*]}; the tests that need them will fail as root"
    fi
  else
    say "not root (or no apt-get): not installing ${wanted[*]}; the tests that need them skip"
  fi
fi

# --- The browser test's driver ---------------------------------------------------------------
if [ ! -d tests/browser/node_modules/playwright-core ]; then
  if command -v npm >/dev/null 2>&1; then
    PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --prefix tests/browser --no-audit --no-fund --quiet \
      || say "npm ci failed: the browser test will say what is missing"
  else
    say "no npm: the browser test will say what is missing"
  fi
fi

# --- The Python clients ----------------------------------------------------------------------
pip_flags=(--quiet --disable-pip-version-check)
[ "$(id -u)" = 0 ] && pip_flags+=(--root-user-action=ignore)
if python3 -m pip install "${pip_flags[@]}" -r tests/python/requirements.txt; then
  # rerun-sdk's CLI collects usage analytics unless it is told not to.
  python3 -m rerun analytics disable >/dev/null
else
  say "pip could not install tests/python/requirements.txt: the Python client tests will fail"
fi
