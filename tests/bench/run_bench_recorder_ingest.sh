#!/usr/bin/env bash
# Recorder ingestion benchmark: plain-SQLite baseline, then N
# simulated devices x 1 kHz DeviceState over DDS into rehab-recorder, inside a
# private network namespace. Prints a comparison table (markdown).
#   tests/bench/run_bench_recorder_ingest.sh [BUILD_DIR] [SECONDS] [DEVICES] [PUBLISHERS] [extra options]
#   e.g. full run:  tests/bench/run_bench_recorder_ingest.sh build 60 1,10,25,50,100 2
#        smoke:     tests/bench/run_bench_recorder_ingest.sh build 3 2 1 --baseline-rows 20000 --require-zero-loss
#        PostgreSQL, two recorders --share-devices (PG_URI: e.g. deploy/postgres/test-server start DIR):
#                   tests/bench/run_bench_recorder_ingest.sh build 20 10,25 2 --formats blocks --pg "$PG_URI" --recorders 2
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=${1:-$here/build}
seconds=${2:-60}
devices=${3:-1,10,25,50,100}
publishers=${4:-2}
shift $(( $# < 4 ? $# : 4 ))
exec "$here/deploy/netns-exec" "$build/bench/bench_recorder_ingest" --seconds "$seconds" --devices "$devices" \
  --publishers "$publishers" --recorder "$build/bin/rehab-recorder" "$@"
