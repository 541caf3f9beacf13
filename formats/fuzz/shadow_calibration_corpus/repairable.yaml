# Defects a repair fixes: FFJ2's 0 deg row is stale (left over from an older
# calibration, so the angle rises then falls along raw) and MFJ3 has two rows
# at 22.5 deg. FFJ3 is fine. XXJ9 is no joint of the Shadow hand.
sr_calibrations: [
  ["FFJ2", [[1162.0, 0.0], [2612.7, 22.5], [2163.96, 45.0], [1737.96, 67.5], [1316.06, 90.0]]],
  ["MFJ3", [[1512.69, 0.0], [1937.99, 22.5], [1927.85, 22.5], [2326.83, 45.0], [2766.05, 67.5],
            [3061.07, 90.0]]],
  ["FFJ3", [[3401.0, 0.0], [2712.0, 22.5], [2001.0, 45.0], [1330.5, 67.5], [644.0, 90.0]]],
  ["XXJ9", [[1000.0, 0.0], [2000.0, 90.0]]],
]
