#!/bin/sh
# The crash soak: goniod killed (SIGKILL) at 100 seeded random moments of a simulated scan, each
# time restarted with --once, must still journal exactly the views of an uninterrupted scan.
# Builds nothing: build goniod_tests first. About 70 s on 2 cores.
#   tests/soak/crash-soak.sh [BUILD_DIR]     (default: build/ in the repository; GONIO_SOAK_KILLS overrides 100)
# On a failure the state directories and goniod's logs stay in ${TMPDIR:-/tmp}/goniod-crash-XXXXXX.
set -eu
build=${1:-$(cd "$(dirname "$0")/../.." && pwd)/build}
test -x "$build/tests/goniod_tests" || { echo "crash-soak: no $build/tests/goniod_tests (build goniod_tests)" >&2; exit 2; }
GONIO_SOAK_KILLS=${GONIO_SOAK_KILLS:-100} exec "$build/tests/goniod_tests" \
  --gtest_filter='GoniodCrash.SigkillAtRandomMomentsThenOnceCompletesTheSameViews'
