# calib/align: time alignment of the sensor and mocap streams (pipeline step 2):
# resampling the sensor stream at mocap timestamps, estimating the clock offset.
add_library(calib_align STATIC resample.cc clock_offset.cc)
target_link_libraries(calib_align PUBLIC
  calib_threads
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::span
  absl::str_format)

calib_test(resample_test DEPS calib_align)
calib_test(clock_offset_test DEPS calib_align calib_sim calib_test_hand)
