# calib/fit: sensor calibration curves (manual tables, affine, rational Hall) and their fits.
add_library(calib_fit STATIC manual_calibration.cc sensor_models.cc sensor_fit.cc)
target_link_libraries(calib_fit PUBLIC
  Ceres::ceres
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)

calib_test(manual_calibration_test DEPS calib_fit)
calib_test(sensor_fit_test DEPS calib_fit calib_sim_obs calib_test_hand)
