#!/usr/bin/env python3
"""Scores a calibration against the simulator's truth (the demo's last table).

  compare_to_truth.py SHOW_JSON ROBOT_JSON TRUTH_JSON

SHOW_JSON is `calibctl --json calibration show` output; ROBOT_JSON the robot
config with the manual (jig) tables; TRUTH_JSON the simulator's truth.json.
For every joint it prints the RMS error over the joint's range of the manual
and of the new calibration against the true sensor curve, in degrees. The
curves are evaluated the way calibd evaluates them (sensor_models.h): affine,
or rational inside its fitted raw range and linear beyond it, then the
corrections; manual tables piecewise-linearly with the end segments extended.
"""
import json
import math
import sys


def manual_angle(table, raw):
    pts = sorted((p.get("raw", 0.0), p.get("angle_deg", 0.0)) for p in table)
    if raw <= pts[0][0]:
        (r0, a0), (r1, a1) = pts[0], pts[1]
    elif raw >= pts[-1][0]:
        (r0, a0), (r1, a1) = pts[-2], pts[-1]
    else:
        i = next(k for k in range(1, len(pts)) if pts[k][0] >= raw)
        (r0, a0), (r1, a1) = pts[i - 1], pts[i]
    return a0 + (a1 - a0) * (raw - r0) / (r1 - r0)


def rational(c, raw):
    x = (raw - c["mu"]) / c["sigma"]
    p, q = c["p"], c["q"]
    return (((p[0] * x + p[1]) * x + p[2]) * x + p[3]) / ((x + q[0]) * x + q[1])


def new_angle(joint, raw):
    if "affine" in joint:
        a = joint["affine"]
        base = a.get("slope_rad_per_count", 0.0) * raw + a.get("offset_rad", 0.0)
    else:
        c = joint["rational"]
        lo, hi = c["raw_min"], c["raw_max"]
        end = min(max(raw, lo), hi)
        h = 1e-3 * (hi - lo)
        slope = (rational(c, min(end + h, hi)) - rational(c, max(end - h, lo))) / (
            min(end + h, hi) - max(end - h, lo))
        base = rational(c, end) + slope * (raw - end)
    return math.degrees(joint.get("correction_offset_rad", 0.0) + joint.get("correction_gain", 1.0) * base)


def main():
    show, robot, truth = (json.load(open(p)) for p in sys.argv[1:4])
    joints = {j["joint"]: j for j in show["result"]["joints"]}
    tables = {s["joint"]: s["manual_calibration"] for s in robot["sensors"]}
    print("%-6s %-6s %10s %10s   (deg RMS over the joint's range vs the true curve)" %
          ("joint", "kind", "manual", "new"))
    worst = {"manual": 0.0, "new": 0.0}
    for sensor in truth["sensors"]:
        name = sensor["joint"]
        j = joints[name]
        lo, hi = sensor["range_deg"]
        pts = [(r, a) for r, a in sensor["true_curve_raw_deg"] if lo <= a <= hi]
        fitted = j.get("joint_status") == "JOINT_OK" and ("affine" in j or "rational" in j)
        e_manual = math.sqrt(sum((manual_angle(tables[name], r) - a) ** 2 for r, a in pts) / len(pts))
        e_new = (math.sqrt(sum((new_angle(j, r) - a) ** 2 for r, a in pts) / len(pts))
                 if fitted else e_manual)
        worst["manual"] = max(worst["manual"], e_manual)
        worst["new"] = max(worst["new"], e_new)
        print("%-6s %-6s %10.3f %10.3f%s" % (name, "hall" if sensor["kind"] == "HALL" else "pot", e_manual, e_new,
                                             "" if fitted else "   (kept manual: " + j.get("joint_status", "") + ")"))
    print("worst joint: manual %.3f deg, new %.3f deg" % (worst["manual"], worst["new"]))


if __name__ == "__main__":
    main()
