#!/usr/bin/env bash
# Scan benchmark: release build, the 20 mm scan of the bundled robot at v1000, then candidates per
# second through the capsule and the quick check, feasible placements fully simulated per second,
# wall time and peak memory (/usr/bin/time -v).
#   scripts/bench_scan.sh [extra scan flags, e.g. --threads 1]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
OUT=${OUT:-target/bench-scan}
TIME=/usr/bin/time
[ -x "$TIME" ] || { apt-get install -y -qq time >/dev/null 2>&1 || true; }
log=$(mktemp)
"$TIME" -v target/release/placement-scan robots/irb1600/irb1600_10_12.urdf --grid 20mm --speed v1000 \
  --out "$OUT" --quiet --json "$@" > "$OUT.summary.json" 2> "$log"
python3 - "$OUT.summary.json" "$log" <<'PY'
import json, re, sys
s = json.load(open(sys.argv[1]))
log = open(sys.argv[2]).read()
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", log).group(1))
c, t, r = s["counts"], s["time_s"], s["throughput_per_s"]
print(f"threads                          {s['settings']['threads']}")
print(f"grid points / candidates         {c['grid_points']} / {c['candidates']}")
print(f"capsule passed                   {c['capsule']['passed']}  ({r['capsule']:.0f} candidates/s)")
print(f"quick check passed               {c['quick']['passed']}  ({r['quick']:.0f} candidates/s)")
print(f"full check passed = simulated    {c['simulated']}  ({r['feasible_fully_simulated']:.0f} feasible placements/s fully simulated)")
print(f"CPU s: quick {t['quick_cpu']:.2f}, full {t['full_cpu']:.2f}, energy {t['energy_cpu']:.2f}")
for p in s["per_speed"]:
    if p["feasible"]:
        print(f"{p['speed']}: best {p['best']['energy_j']:.2f} J at ({p['best']['x']}, {p['best']['y']}, {p['best']['z']}), "
              f"worst {p['worst']['energy_j']:.2f} J at ({p['worst']['x']}, {p['worst']['y']}, {p['worst']['z']}), spread {p['spread_percent']:.1f} %")
print(f"wall time                        {s['wall_time_s']:.2f} s")
print(f"peak memory                      {rss / 1024:.1f} MiB")
PY
rm -f "$log"
