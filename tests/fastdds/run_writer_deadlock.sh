#!/usr/bin/env bash
# run_writer_deadlock.sh TEST_BINARY RUNS LOG_DIR [TEST ARGS...]: runs the
# writer deadlock test RUNS times, one after the other, each in a network
# namespace of its own, and counts the runs that wedged (exit 3). TEST ARGS
# go to the binary (e.g. --gtest_filter=*Sync*); REHAB_FDDS_* variables pass
# through (test_writer_deadlock.cpp). Prints one line per run and a total.
set -euo pipefail
bin=$1 runs=$2 logs=$3
shift 3
here=$(cd "$(dirname "$0")" && pwd)
netns=$here/../../deploy/netns-exec
mkdir -p "$logs"
wedged=0 passed=0 other=0
for ((i = 1; i <= runs; i++)); do
  log=$logs/run-$i.log
  start=$(date +%s)
  rc=0
  REHAB_FDDS_STACKS=$logs/stacks-$i.txt timeout $((2 * ${REHAB_FDDS_SECONDS:-30} + 120)) "$netns" --fresh "$bin" --gtest_brief=1 "$@" >"$log" 2>&1 || rc=$?
  took=$(($(date +%s) - start))
  case $rc in
    0) passed=$((passed + 1)); what=$(grep -o 'not wedged (.*' "$log" | tr '\n' ' ' || true) ;;
    3) wedged=$((wedged + 1)); what=$(grep -o 'WEDGED ([a-z]*) [0-9.]* s into the run' "$log" || true) ;;
    *) other=$((other + 1)); what="exit $rc" ;;
  esac
  echo "run $i: rc=$rc ${took}s $what"
done
echo "writer deadlock: $wedged wedged, $passed not wedged, $other other, of $runs runs (logs in $logs)"
