#!/usr/bin/env python3
"""Writes a synthetic session (mocap.csv, sensors.csv) for the built-in hand.

This is data-plane demo data: smooth marker motion and sensor sweeps in the
documented CSV formats (README, "CSV formats"), with ~5% occlusion, on two
clocks 8 ms apart. It is NOT kinematically consistent; the session simulator
with known ground truth lives in the engine (calibctl simulate).
"""
import argparse
import json
import math
import os
import random


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--config", required=True, help="robot config JSON (marker ids, joints)")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--mocap-rate-hz", type=float, default=480.0)
    parser.add_argument("--sensor-rate-hz", type=float, default=1000.0)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", required=True, help="output directory")
    args = parser.parse_args()

    with open(args.config) as f:
        config = json.load(f)
    markers = [m["id"] for m in config["markers"]]
    joints = [s["joint"] for s in config["sensors"]]
    rng = random.Random(args.seed)
    phases = [rng.uniform(0, 2 * math.pi) for _ in range(3 * len(markers) + len(joints))]
    amplitudes = [rng.uniform(600, 1800) for _ in joints]

    with open(os.path.join(args.out, "mocap.csv"), "w") as f:
        f.write("# synthetic demo session, millimetres, mocap clock\n")
        f.write("timestamp_s," + ",".join(f"{m}.{a}" for m in markers for a in "xyz") + "\n")
        for i in range(int(args.seconds * args.mocap_rate_hz)):
            t = i / args.mocap_rate_hz
            cells = [f"{t:.6f}"]
            for k, _ in enumerate(markers):
                if rng.random() < 0.05:
                    cells += ["", "", ""]
                    continue
                for a in range(3):
                    base = 100.0 + 20.0 * k + 5.0 * a
                    value = base + 15.0 * math.sin(0.7 * t + phases[3 * k + a]) + rng.gauss(0, 0.5)
                    cells.append(f"{value:.3f}")
            f.write(",".join(cells) + "\n")

    with open(os.path.join(args.out, "sensors.csv"), "w") as f:
        f.write("timestamp_s," + ",".join(joints) + "\n")
        offset = 3 * len(markers)
        for i in range(int(args.seconds * args.sensor_rate_hz)):
            t = 0.008 + i / args.sensor_rate_hz
            raw = [round(2048 + amplitudes[j] * math.sin(0.5 * t + phases[offset + j])) for j in range(len(joints))]
            f.write(f"{t:.6f}," + ",".join(str(r) for r in raw) + "\n")
    print(f"wrote {args.out}/mocap.csv ({len(markers)} markers) and {args.out}/sensors.csv "
          f"({len(joints)} joints), {args.seconds:g} s")


if __name__ == "__main__":
    main()
