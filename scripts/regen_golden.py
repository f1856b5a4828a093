#!/usr/bin/env python3
"""Regenerate tests/golden/reference_placements.json, the regression set of reference placements.

Picks, from coarse scans of a bundled robot (`--robot irb1600`, the default, writes
tests/golden/reference_placements.json; `--robot irb2400` writes tests/golden/irb2400_placements.json
for robots/irb2400 with its identified mass data and its 630 mm cube): the best and the worst placement of a 100 mm scan at
v1000, a placement rejected for joint speed (reject policy) where a wrist or shoulder axis races
near a singularity, one rejected for a collision, and one unreachable; then records what
`placement-scan check` says of each (status, stage, energy). Run it only when the physics changes
on purpose, and review the diff:

    cargo build --release && python3 scripts/regen_golden.py [--robot irb2400] [--refresh]

`--refresh` keeps the recorded cases (the same placements and arguments) and records what `check`
says of them now, printing each energy's and cycle time's relative change: the bound to state when
a deliberate change (a finer or coarser timing grid, say) moves the numbers.
"""
import csv
import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "placement-scan")
ROBOTS = {
    "irb1600": ("robots/irb1600/irb1600_10_12.urdf", [], "reference_placements.json"),
    "irb2400": (
        "robots/irb2400/irb2400.urdf",
        ["--inertials", "robots/irb2400/irb2400.inertials.toml", "--trajectory", "trajectories/iso9283_cube_630mm.toml"],
        "irb2400_placements.json",
    ),
}
ROBOT = sys.argv[sys.argv.index("--robot") + 1] if "--robot" in sys.argv else "irb1600"
URDF, ROBOT_ARGS, GOLDEN = ROBOTS[ROBOT]


def run(*args, ok=(0, 1)):
    p = subprocess.run([BIN, *args], cwd=ROOT, capture_output=True, text=True)
    if p.returncode not in ok:
        sys.exit(f"placement-scan {' '.join(args)}: exit {p.returncode}: {p.stderr}")
    return p.stdout


def scan(extra):
    out = tempfile.mkdtemp()
    run(URDF, *ROBOT_ARGS, "--grid", "100mm", "--quiet", "--out", out, *extra)
    with open(os.path.join(out, "placements.csv")) as f:
        return list(csv.DictReader(f))


def at(row):
    return f"{row['x']},{row['y']},{row['z']}"


def record(name, args):
    v = json.loads(run("check", URDF, *ROBOT_ARGS, "--json", *args))
    case = {"name": name, "args": args, "status": v["status"]}
    if v["status"] == "feasible":
        case["energy_j"] = v["energy_j"]
        case["cycle_time_s"] = v["cycle_time_s"]
    else:
        case["stage"] = v["stage"]
        case["detail"] = v["detail"]
    return case


def write(path, cases):
    golden = {"generated_by": "scripts/regen_golden.py", "robot": URDF, "cases": cases}
    if ROBOT_ARGS:
        golden = {"generated_by": f"scripts/regen_golden.py --robot {ROBOT}", "robot": URDF, "robot_args": ROBOT_ARGS, "cases": cases}
    with open(path, "w") as f:
        json.dump(golden, f, indent=2)
        f.write("\n")
    print(f"wrote {path} ({len(cases)} cases)")


def refresh(path):
    with open(path) as f:
        old = json.load(f)["cases"]
    cases = []
    for was in old:
        case = record(was["name"], was["args"])
        if case["status"] != was["status"]:
            sys.exit(f"{was['name']}: status {was['status']} became {case['status']}: regenerate without --refresh and review")
        for key in ("energy_j", "cycle_time_s"):
            if key in was:
                print(f"{was['name']}: {key} {was[key]:.9g} -> {case[key]:.9g} ({case[key] / was[key] - 1:+.3e})")
        cases.append(case)
    write(path, cases)


def main():
    path = os.path.join(ROOT, "tests", "golden", GOLDEN)
    if "--refresh" in sys.argv:
        refresh(path)
        return
    rows = scan(["--speed", "v1000"])
    feasible = [r for r in rows if r["status"] == "feasible"]
    picks = [
        ("best of the 100 mm scan at v1000", feasible[0], []),
        ("worst of the 100 mm scan at v1000", feasible[-1], []),
        ("unreachable", next(r for r in rows if r["status"] == "unreachable"), []),
        ("collision", next(r for r in rows if r["status"] == "collision"), []),
    ]
    rejected = scan(["--speed", "v1000", "--on-joint-speed", "reject"])
    fast = [r for r in rejected if r["status"] == "joint_speed"]
    near_singular = [r for r in fast if any(f"axis {a} speed" in r["detail"] for a in (1, 4, 6))]
    picks.append(("joint speed near a singularity (reject policy)", (near_singular or fast)[0], ["--on-joint-speed", "reject"]))
    cases = [record(name, ["--at", at(row), "--speed", "v1000", *extra]) for name, row, extra in picks]
    write(path, cases)


if __name__ == "__main__":
    main()
