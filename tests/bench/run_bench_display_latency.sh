#!/usr/bin/env bash
# Patient-display latency against the real device service (issue 9): the
# main job (deploy/run-demo: clinic, recorder, rehab-device on the simulated
# robot, the demo plan) runs while rehab-display shows its device in headless
# Chromium; latency is sampled in 5 s windows for the whole plan.
#   tests/bench/run_bench_display_latency.sh [BUILD_DIR] [--ulrr]
# As root (a private network namespace). Needs the build's npm packages
# (build/npm/display, made by the build).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "${1:-$here/build}" && pwd)
model=spindle
[[ "${2:-}" == --ulrr ]] && model=ulrr
if [[ "${REHAB_IN_NETNS:-}" != 1 ]]; then
  exec "$here/deploy/netns-exec" "$0" "$build" "${2:-}"
fi
work=$(mktemp -d /tmp/rehab-display-latency.XXXXXX)
out="$work/latency.json"
echo "display latency, $model, real rehab-device via deploy/run-demo (data in $work)"
node "$here/tests/bench/display_latency.mjs" "$build/bin/rehab-display" "$model-demo" \
  "$build/npm/display/node_modules" "$out" 300 &
meter=$!
"$here/deploy/run-demo" --no-build --build-dir "$build" --data-dir "$work/demo" --port 18490 \
  $([[ $model == ulrr ]] && echo --ulrr) >"$work/demo.log" 2>&1 || echo "run-demo failed: see $work/demo.log"
touch "$out.stop"
wait "$meter"
python3 - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
w = [x for x in d["windows"] if x["page"]["count"] > 0 and not x.get("partial")]
def worst(key, q): return max(x[key][q] for x in w) if w else float("nan")
frames = sum(x["page"]["count"] for x in w)
print(f"windows {len(w)}, frames {frames}: page p99 worst window {worst('page','p99_ms'):.1f} ms, "
      f"median of window p99s {sorted(x['page']['p99_ms'] for x in w)[len(w)//2]:.1f} ms, max {worst('page','max_ms'):.1f} ms; "
      f"bridge p99 worst {worst('bridge','p99_ms'):.1f} ms; load {min(x['load'] for x in w):.1f}-{max(x['load'] for x in w):.1f} on {d['cores']} cores")
print("target: p99 <= 50 ms from the device's state sample to the screen")
PY
