# Jig calibration of a lab hand in the list form sr_config uses today:
# one entry per joint, [raw count, angle in degrees] rows in jig order.
sr_calibrations: [
  ["FFJ3", [[3401.0, 0.0], [2712.0, 22.5], [2001.0, 45.0], [1330.5, 67.5], [644.0, 90.0]]],  # FFJ3
  ['FFJ4', [ [880.0, -20.0],
             [1090.0, -10.0],
             [1460.0, 0.0],
             [1880.0, 10.0],
             [2140.0, 20.0] ]],   # FFJ4, one row per line
  ["WRJ2", [[2650.0, -20.0], [2200.0, -10.0], [1620.0, 0.0], [1090.0, 10.0]]],
]
