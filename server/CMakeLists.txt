# calibd: gRPC services, auth, validation at the edge.
add_library(calib_server STATIC
  active_calibration_handlers.cc
  auth.cc
  calib_service.cc
  calibration_compare.cc
  calibration_handlers.cc
  calibration_jobs.cc
  calibration_result_proto.cc
  calibration_runner.cc
  compare_handler.cc
  core_budget.cc
  import_handlers.cc
  import_mocap_reactor.cc
  model_snapshot.cc
  resource_names.cc
  robot_validation.cc
  sample_batches.cc
  sample_service.cc
  server.cc
  stream_reactors.cc
  stream_supervisor.cc
  thread_priority.cc
  upload_reactor.cc
  upload_workers.cc)
target_link_libraries(calib_server PUBLIC
  calib_proto calib_engine calib_storage calib_calibrate calib_spec_proto calib_export
  calib_stage_proto calib_formats
  gRPC::grpc++ gRPC::grpc++_reflection protobuf::libprotobuf
  absl::status absl::statusor absl::strings absl::str_format absl::time absl::flat_hash_map
  absl::flat_hash_set absl::synchronization OpenSSL::Crypto Threads::Threads)
target_compile_definitions(calib_server PUBLIC CALIB_VERSION="${PROJECT_VERSION}")

add_executable(calibd calibd.cc)
target_compile_definitions(calibd PRIVATE CALIB_DEFAULT_MODELS_DIR="${CALIB_MODELS_DIR}")
target_link_libraries(calibd PRIVATE calib_server)

calib_test(auth_test DEPS calib_server)
calib_test(core_budget_test DEPS calib_server)
calib_test(resource_names_test DEPS calib_server)
calib_test(sample_batches_test DEPS calib_server)
calib_test(calibration_compare_test DEPS calib_server)
calib_test(robot_validation_test DEPS calib_server)
calib_test(calibration_jobs_test DEPS calib_server)
calib_test(calibration_runner_test DEPS calib_server)
calib_test(stream_supervisor_test DEPS calib_server)
calib_test(upload_workers_test DEPS calib_server)
calib_test(thread_priority_test DEPS calib_server)
calib_test(server_test DEPS calib_server)

# Fuzz harnesses (upload batches, robot configs) and their corpus replay.
add_subdirectory(fuzz)

# Exporting a calibration result as files: JSON, Shadow calibration.yaml, paper form.
add_library(calib_export STATIC calibration_export.cc calibration_export_model.cc)
target_link_libraries(calib_export PUBLIC
  calib_messages calib_fit calib_curve_proto calib_stage_proto nlohmann_json::nlohmann_json
  tinyxml2::tinyxml2
  absl::status absl::statusor absl::strings absl::str_format absl::flat_hash_set)
calib_test(calibration_export_test DEPS calib_export yaml-cpp)
calib_test(calibration_export_model_test DEPS calib_server calib_test_hand)
