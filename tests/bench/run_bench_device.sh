#!/usr/bin/env bash
# Runs the device-loop benchmark (baseline, then DDS to a subscriber process)
# inside a private network namespace and prints the comparison.
#   tests/bench/run_bench_device.sh [BUILD_DIR] [SECONDS] [spindle|ulrr] [SPIN_US] [RT_CPU]
# SPIN_US > 0 adds the same two runs with the hybrid wait (--rt-spin-us).
# RT_CPU >= 0: the control thread alone on that CPU, everything else on the others.
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$here/build}
seconds=${2:-60}
device=${3:-spindle}
spin=${4:-0}
rt_cpu=${5:--1}
exec "$here/deploy/netns-exec" "$build/bench/bench_device" --seconds "$seconds" --device "$device" --spin-us "$spin" \
  --rt-cpu "$rt_cpu"
