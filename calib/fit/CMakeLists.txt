# calib/fit: sensor calibration curves (manual tables, affine, rational Hall) and their fits.
add_library(calib_fit STATIC manual_calibration.cc sensor_models.cc sensor_fit.cc)
target_link_libraries(calib_fit PUBLIC
  Ceres::ceres
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)

# A stored result's fitted curve read back from the wire (calib.v1.JointResult).
add_library(calib_curve_proto STATIC curve_proto.cc)
target_link_libraries(calib_curve_proto PUBLIC calib_fit calib_messages calib_stage_proto)
calib_test(curve_proto_test DEPS calib_curve_proto)

calib_test(manual_calibration_test DEPS calib_fit)
calib_test(sensor_fit_test DEPS calib_fit calib_sim_obs calib_test_hand)
