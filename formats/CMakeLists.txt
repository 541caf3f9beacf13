# calib_formats: the lab's file formats, read the same way by calibctl and by
# calibd's import calls (ImportMocap, ImportManualCalibration): CSV sample
# tables, C3D points mapped to a robot's markers, Shadow calibration.yaml jig
# tables, and the deterministic split of tables into upload batches.

add_library(calib_formats STATIC
  batching.cc
  c3d_mocap.cc
  csv.cc
  shadow_calibration.cc
  shadow_table_defects.cc)
target_link_libraries(calib_formats PUBLIC
  calib_io
  calib_proto
  yaml-cpp
  absl::status
  absl::statusor
  absl::strings)

calib_test(csv_test DEPS calib_formats)
calib_test(batching_test DEPS calib_formats)
calib_test(c3d_mocap_test DEPS calib_formats)
# The round trip imports ExportShadowYaml output (server/calibration_export.h);
# the built-in robot config is read with the client's config loader.
calib_test(shadow_calibration_test DEPS calib_formats calib_export calib_client)
add_subdirectory(fuzz)
