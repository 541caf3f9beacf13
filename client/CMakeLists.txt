# calibctl, the command-line client, and calib_client, the library under it
# (connection settings, token-carrying channel, uploader, config file; the
# sample and calibration file formats are formats/).

add_library(calib_client STATIC
  client.cc
  config_file.cc
  uploader.cc)
target_link_libraries(calib_client PUBLIC
  calib_formats
  calib_compose
  calib_io
  calib_proto
  gRPC::grpc++
  protobuf::libprotobuf
  yaml-cpp
  nlohmann_json::nlohmann_json
  absl::status
  absl::statusor
  absl::strings
  absl::time)

# The HTML calibration report of `calibctl report` (client/report/).
add_subdirectory(report)

# CLI11 is header-only (Debian's libcli11-dev, <CLI/CLI.hpp>); its CMake
# package may be missing, so the target is used only when it exists.
add_executable(calibctl
  active_calibration_commands.cc
  calibctl.cc
  calibrate_command.cc
  calibration_commands.cc
  calibration_report.cc
  cli_common.cc
  progress.cc
  report_command.cc
  robot_commands.cc
  session_commands.cc
  simulate_command.cc
  transfer_commands.cc)
# simulate runs the engine's simulator in the client (no server needed);
# calibrate's progress display redraws from a thread (absl::Mutex).
target_link_libraries(calibctl PRIVATE calib_client calib_sim calib_spec_proto
  calib_report calib_stage_proto absl::synchronization)
target_compile_definitions(calibctl PRIVATE CALIB_DEFAULT_MODELS_DIR="${CALIB_MODELS_DIR}")
if(TARGET CLI11::CLI11)
  target_link_libraries(calibctl PRIVATE CLI11::CLI11)
endif()

calib_test(config_file_test DEPS calib_client)
calib_test(client_test DEPS calib_client)
calib_test(uploader_test DEPS calib_client)

# calibctl end to end: the binary against a real calibd ($CALIBCTL, $CALIBD).
calib_test(calibctl_e2e_test DEPS calib_client calib_test_support LABELS integration)
calib_test(calibctl_robot_import_e2e_test DEPS calib_client calib_test_support
  LABELS integration)
# calibctl upload --mocap file.c3d end to end, on the tests/data/c3d samples.
calib_test(calibctl_c3d_e2e_test DEPS calib_client calib_test_support LABELS integration)
