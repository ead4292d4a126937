#!/usr/bin/env bash
# Patient-display latency against the real device service: the
# main job (deploy/run-demo: clinic, recorder, rehab-device on the simulated
# robot, the demo plan) runs while rehab-display shows its device in headless
# Chromium; latency is sampled in 5 s windows for the whole plan.
#   tests/bench/run_bench_display_latency.sh [BUILD_DIR] [--ulrr] [--repeat N] [--variants SPEC]
# SPEC: 'name|page query|rehab-display options;...', run in turn (ABAB...)
# so that the machine's drift hits every variant alike. The default compares
# the page as it is (frames at up to 120 Hz, the 3D view at 400x250 pixels on
# a software renderer) with the earlier settings as the baseline (60 Hz,
# 480x300; its 40 draw calls per ADL object are not reproduced).
# As root (a private network namespace). Needs the build's npm packages
# (build/npm/display, made by the build).
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=$(cd "${1:-$here/build}" && pwd)
shift || true
model=spindle
repeat=1
variants='current||;baseline: 60 Hz, 480x300|?pixels=144000|--frame-rate 60'
args=("$@")
while (($#)); do
  case "$1" in
    --ulrr) model=ulrr ;;
    --repeat) repeat=$2; shift ;;
    --variants) variants=$2; shift ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
if [[ "${REHAB_IN_NETNS:-}" != 1 ]]; then
  exec "$here/deploy/netns-exec" "$0" "$build" "${args[@]}"
fi
work=$(mktemp -d /tmp/rehab-display-latency.XXXXXX)
echo "display latency, $model, real rehab-device via deploy/run-demo (data in $work)"
IFS=';' read -r -a specs <<<"$variants"
runs=()
for ((r = 1; r <= repeat; r++)); do
  for i in "${!specs[@]}"; do
    IFS='|' read -r name query opts <<<"${specs[$i]}"
    out="$work/v$i-r$r.json"
    echo "== $name (run $r of $repeat)"
    BENCH_PAGE_QUERY="$query" BENCH_DISPLAY_ARGS="$opts" node --experimental-websocket \
      "$here/tests/bench/display_latency.mjs" "$build/bin/rehab-display" "$model-demo" \
      "$build/npm/display/node_modules" "$out" 300 &
    meter=$!
    "$here/deploy/run-demo" --no-build --build-dir "$build" --data-dir "$work/demo-v$i-r$r" --port 18490 \
      $([[ $model == ulrr ]] && echo --ulrr) >"$work/demo-v$i-r$r.log" 2>&1 ||
      echo "run-demo failed: see $work/demo-v$i-r$r.log"
    touch "$out.stop"
    wait "$meter"
    runs+=("$i|$name|$out")
  done
done
python3 - "${runs[@]}" <<'PY'
import json, sys
by = {}
for arg in sys.argv[1:]:
    i, name, path = arg.split("|", 2)
    d = json.load(open(path))
    by.setdefault((int(i), name), []).append(d)
def q(a, p):
    a = sorted(a)
    return a[min(len(a) - 1, int(p * len(a)))] if a else float("nan")
print("target: p99 <= 50 ms from the device's state sample to the screen")
print(f"{'variant':44} windows frames  p50   p99 all frames  window p99: median worst  bridge p99  load")
print("(p50 and p99 over every frame drawn in the kept windows; window p99 per 5 s window)")
for (i, name), ds in sorted(by.items()):
    w = [x for d in ds for x in d["windows"] if x["page"]["count"] > 0 and not x.get("partial")]
    # Every frame drawn in the kept windows (the page's trace): pooled percentiles.
    tot = [t[3] - t[0] for x in w for t in x.get("trace", [])]
    p99s = sorted(x["page"]["p99_ms"] for x in w)
    print(f"{name[:44]:44} {len(w):7} {len(tot):6} {q(tot, .5):5.1f} {q(tot, .99):6.1f} ms       "
          f"{p99s[len(p99s) // 2] if p99s else float('nan'):6.1f} {max(p99s) if p99s else float('nan'):6.1f} ms"
          f"  {max(x['bridge']['p99_ms'] for x in w) if w else float('nan'):6.1f} ms"
          f"  {min(x['load'] for x in w):.1f}-{max(x['load'] for x in w):.1f}")
PY
