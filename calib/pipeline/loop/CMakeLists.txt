# calib/pipeline/loop: fingertip loop closure (paper III-C: the thumb base
# joints' correction) and the fingertip loop test (IV-A: validation).
add_library(calib_loop STATIC loop_test.cc loop_closure_fit.cc loop_consistency.cc)
target_link_libraries(calib_loop PUBLIC
  calib_pipeline
  calib_threads
  Ceres::ceres
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)

calib_test(loop_test_test DEPS calib_loop calib_test_sessions)
calib_test(loop_closure_fit_test DEPS calib_loop calib_test_sessions)
calib_test(loop_consistency_test DEPS calib_loop calib_test_sessions)
