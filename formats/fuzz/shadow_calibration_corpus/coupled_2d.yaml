# THJ1's sensor reads THJ2's position too (up to 160 counts, several
# degrees): THJ1 cannot have a table of its own. THJ2's sensor does not see
# THJ1 (a count or two), so THJ2 splits off and imports.
sr_calibrations: [
  ["FFJ3", [[3401.0, 0.0], [2712.0, 22.5], [2001.0, 45.0], [1330.5, 67.5], [644.0, 90.0]]],
]
sr_calibrations_coupled: [
  [["THJ1", "THJ2"], [[[1000.0, 1700.0], 0.0, -40.0],
                      [[1160.0, 2100.0], 0.0, 40.0],
                      [[2000.0, 1701.0], 45.0, -40.0],
                      [[2160.0, 2099.0], 45.0, 40.0],
                      [[3000.0, 1702.0], 90.0, -40.0],
                      [[3160.0, 2101.0], 90.0, 40.0]]],
]
