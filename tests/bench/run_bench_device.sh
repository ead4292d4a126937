#!/usr/bin/env bash
# Runs the device-loop benchmark (baseline, then DDS to a subscriber process)
# inside a private network namespace and prints the comparison.
#   tests/bench/run_bench_device.sh [BUILD_DIR] [SECONDS] [spindle|ulrr] [SPIN_US]
# SPIN_US > 0 adds the same two runs with the hybrid wait (--rt-spin-us).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$here/build}
seconds=${2:-60}
device=${3:-spindle}
spin=${4:-0}
exec "$here/deploy/netns-exec" "$build/bench/bench_device" --seconds "$seconds" --device "$device" --spin-us "$spin"
