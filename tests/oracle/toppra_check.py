#!/usr/bin/env python3
"""Cross-check placement-scan's path timing against TOPP-RA (`toppra` from PyPI), an independent
time-optimal path parametrisation (reachability analysis, Pham & Pham 2018).

For several placements of the bundled ISO cube and programmed speeds, `placement-scan trace`
gives the sampled joint path q(t) and TCP positions; the script rebuilds the geometric path
q(s) (s = TCP arc length, from the trace's TCP positions) of every stop-to-stop stretch, adds
s itself as a seventh coordinate (its speed limit is the programmed TCP speed, its acceleration
limit the controller cap `--tcp-acc`), and lets toppra find the minimum time under the same joint
speed and acceleration limits (98 % of the URDF speeds and of the drives file's accelerations,
the margin placement-scan plans against). The bundled motors' torque limits do not bind on these
placements (the timing keeps the unlimited plan; checked by `--on-torque-limit reject` passing),
so toppra gets no torque constraint.

Checks, with T* the sum of toppra's stretch durations:
- without a jerk limit (`--tcp-jerk inf`): T* (1 - TOL_BELOW) <= T <= T* (1 + TOL_ABOVE);
- with the default jerk limit: T >= T* (1 - TOL_BELOW) and T - T* <= JERK_SLACK TV/(2J), the time
  that rounding every jump of toppra's path acceleration by a ramp at jerk J costs (see below and
  README "Motion timing").

Usage: python tests/oracle/toppra_check.py BINARY  (run by scripts/test.sh in its own venv)
"""
import csv
import math
import os
import subprocess
import sys
import tempfile
import tomllib
import xml.etree.ElementTree as ET

import numpy as np
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
URDF = os.path.join(ROOT, "robots", "irb1600", "irb1600_10_12.urdf")
DRIVES = os.path.join(ROOT, "robots", "irb1600", "irb1600_10_12.drives.toml")
# The margin of placement-scan's timing (MotionOptions::limit_margin).
MARGIN = 0.98
# The controller cap on the TCP acceleration (CONTROLLER_TCP_ACCELERATION_CAP_M_S2).
TCP_ACC_CAP = 30.0
# Sides of the ISO cube rectangle (m): the stops of the path, in order.
SIDES = [0.4, 0.4 * math.sqrt(2.0), 0.4, 0.4 * math.sqrt(2.0)]
# Our time may fall below toppra's by discretisation (ours 4 mm, toppra 2 mm, different schemes;
# measured at most 0.05 %; 0.11 % when ours was 2 mm too): 0.3 %.
TOL_BELOW = 0.003
# Without jerk, within 1 % above toppra's optimum (measured at most 0.62 %, at -0.3,0.7,0.1 v1000,
# 0.00 % when ours was 2 mm: there our forward-backward pass loses time in proportion to the step,
# 2.9137 / 2.9276 / 2.9474 / 2.9717 s on 1 / 2 / 4 / 8 mm, toppra 2.9292 s).
TOL_ABOVE = 0.01
# The default path jerk limit (m/s³).
JERK = 50.0
# Turning a time-optimal profile's jump of acceleration by da into a ramp at jerk J costs da/(2J)
# (each corner of a trapezoid rounded by an S-curve of the same peak acceleration), so the
# jerk-limited optimum is near T* + TV/(2J), TV the total variation of toppra's path
# acceleration from rest to rest. Our passes plan at 95 % of J and are not optimal at every
# corner, but stay below that estimate (measured 0.4-0.6 of it): allowed up to JERK_SLACK times it.
JERK_SLACK = 1.0
CASES = [
    ("0.7,-0.2,0.5", "v1000"),
    ("0.7,-0.2,0.5", "vmax"),
    ("-0.2,-0.8,0.5", "v500"),
    ("-0.2,-0.8,0.5", "vmax"),
    ("-0.3,0.7,0.1", "v1000"),
]


def run(binary, *args):
    p = subprocess.run([binary, *args], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"placement-scan {' '.join(args)} failed ({p.returncode}): {p.stderr}")
    return p.stdout


def limits():
    root = ET.parse(URDF).getroot()
    speed = [float(j.find("limit").get("velocity")) for j in root.iter("joint") if j.get("type") == "revolute"]
    with open(DRIVES, "rb") as f:
        d = tomllib.load(f)
    acc = [float(a["acceleration_limit_rad_s2"]) for a in d["axis"]]
    assert len(speed) == 6 and len(acc) == 6, (speed, acc)
    return np.array(speed), np.array(acc)


def trace(binary, at, speed, jerk):
    out = os.path.join(tempfile.mkdtemp(), "trace.csv")
    run(binary, "trace", URDF, f"--at={at}", "--speed", speed, "--tcp-jerk", jerk, "--out", out)
    with open(out) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    p = np.array([[float(r[c]) for c in "xyz"] for r in rows])
    q = np.array([[float(r[f"q{i}"]) for i in range(1, 7)] for r in rows])
    return t, p, q


def toppra_time(p, q, speed_m_s, qd_max, qdd_max):
    """Sum of toppra's minimum durations over the stop-to-stop stretches of one traced path."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    stops = np.concatenate([[0.0], np.cumsum(SIDES)])
    assert abs(s[-1] - stops[-1]) < 1e-4, f"traced path length {s[-1]} m, expected {stops[-1]}"
    total = 0.0
    variation = 0.0
    for a, b in zip(stops[:-1], stops[1:]):
        # Samples of the stretch, thinned to >= 1 mm apart (samples crowd near the stops); the
        # samples nearest the stops stand for them (within micrometres: the TCP is nearly at rest).
        idx = np.where((s >= a - 1e-6) & (s <= b + 1e-6))[0]
        keep = [idx[0]]
        for k in idx[1:-1]:
            if s[k] - s[keep[-1]] >= 1e-3 and s[idx[-1]] - s[k] >= 1e-3:
                keep.append(k)
        keep.append(idx[-1])
        ss = s[keep] - s[keep[0]]
        way = np.hstack([q[keep], ss[:, None]])
        path = ta.SplineInterpolator(ss, way)
        vlim = np.concatenate([MARGIN * qd_max, [speed_m_s]])
        alim = np.concatenate([MARGIN * qdd_max, [TCP_ACC_CAP]])
        pc_vel = constraint.JointVelocityConstraint(np.vstack([-vlim, vlim]).T)
        pc_acc = constraint.JointAccelerationConstraint(np.vstack([-alim, alim]).T)
        n = int(math.ceil(ss[-1] / 0.002))
        grid = np.linspace(0.0, ss[-1], n + 1)
        inst = algo.TOPPRA([pc_vel, pc_acc], path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
        inst.compute_parameterization(0, 0)
        data = inst.problem_data
        if data.return_code != algo.ParameterizationReturnCode.Ok:
            sys.exit(f"toppra found no parametrisation of the stretch {a:.4f}..{b:.4f} m: {data.return_code}")
        sd, sdd = np.maximum(np.asarray(data.sd_vec), 0.0), np.asarray(data.sdd_vec)
        h = np.diff(np.asarray(data.gridpoints))
        total += float(np.sum(2.0 * h / (sd[:-1] + sd[1:])))
        # Total variation of the path acceleration, from rest to rest.
        acc = np.concatenate([[0.0], sdd, [0.0]])
        variation += float(np.sum(np.abs(np.diff(acc))))
    return total, variation


def main():
    binary = sys.argv[1]
    qd_max, qdd_max = limits()
    failures = []
    for at, speed in CASES:
        v = 1e3 if speed == "vmax" else float(speed[1:]) * 1e-3
        t0, p0, q0 = trace(binary, at, speed, "inf")
        t1, _, _ = trace(binary, at, speed, "50")
        run(binary, "check", URDF, f"--at={at}", "--speed", speed, "--on-torque-limit", "reject")
        optimum, variation = toppra_time(p0, q0, v, qd_max, qdd_max)
        ours, ours_jerk = t0[-1], t1[-1]
        bound = JERK_SLACK * variation / (2.0 * JERK)
        print(
            f"{at:>14} {speed:>5}: toppra {optimum:.4f} s, ours without jerk limit {ours:.4f} s "
            f"({100 * (ours / optimum - 1):+.2f} %), with jerk 50 m/s³ {ours_jerk:.4f} s "
            f"(+{ours_jerk - optimum:.3f} s, {(ours_jerk - optimum) / (variation / (2 * JERK)):.2f} x TV/2J, bound {bound:.3f} s)"
        )
        if not optimum * (1 - TOL_BELOW) <= ours <= optimum * (1 + TOL_ABOVE):
            failures.append(f"{at} {speed}: {ours} s without jerk against toppra's {optimum} s")
        if not optimum * (1 - TOL_BELOW) <= ours_jerk <= optimum + bound:
            failures.append(f"{at} {speed}: {ours_jerk} s with jerk against toppra's {optimum} s")
    if failures:
        sys.exit("toppra check failed:\n  " + "\n  ".join(failures))
    print(f"toppra check passed: {len(CASES)} placements and speeds")


if __name__ == "__main__":
    main()
