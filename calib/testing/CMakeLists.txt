# Test utilities shared by the tests and benchmarks (their libraries are
# declared with the code they exercise: calib/CMakeLists.txt, calib/pipeline).
calib_test(kinematic_truth_test DEPS calib_test_sessions)
