# filled in by the calib work
