#!/usr/bin/env bash
# One command for a new user and for CI: set up, build, run the whole test suite.
# Extra arguments go to ctest (e.g. -R Camera).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
cd "${BUILD_DIR:-$root/build}"
exec ctest --output-on-failure --timeout 600 -j 2 "$@"
