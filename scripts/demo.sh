#!/usr/bin/env bash
# One command for a new user: set up, build, run the demo on its embedded defaults.
# Extra arguments go to `spacevla demo` (try --help).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
exec "${BUILD_DIR:-$root/build}/experiments/spacevla" demo "$@"
