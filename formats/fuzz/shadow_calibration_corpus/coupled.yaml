# A thumb whose THJ4 and THJ5 were calibrated together on a 3x3 jig grid.
# Each sensor barely sees the other joint (a count or two), so each joint's
# angle is a function of its own raw value and the pair splits into two
# tables. THJ4 also has its own table, which the coupled entry overrides.
sr_calibrations: [
  ["FFJ3", [[3401.0, 0.0], [2712.0, 22.5], [2001.0, 45.0], [1330.5, 67.5], [644.0, 90.0]]],
  ["THJ4", [[1591.0, 0.0], [1880.0, 22.5], [2154.0, 45.0], [2396.0, 67.5]]],
]
sr_calibrations_coupled: [
  [["THJ4", "THJ5"], [[[1601.0, 3020.0], 0.0, -60.0],
                      [[1600.0, 2000.0], 0.0, 0.0],
                      [[1599.0, 980.0], 0.0, 60.0],
                      [[1871.0, 3022.0], 22.5, -60.0],
                      [[1870.0, 2001.0], 22.5, 0.0],
                      [[1869.0, 979.0], 22.5, 60.0],
                      [[2141.0, 3024.0], 45.0, -60.0],
                      [[2140.0, 2002.0], 45.0, 0.0],
                      [[2139.0, 981.0], 45.0, 60.0]]],
]
