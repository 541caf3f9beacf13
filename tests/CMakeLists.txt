# Integration tests: the real calibd on loopback with a real SQLite file,
# driven through the generated stubs.
add_library(calib_test_support STATIC calibctl_fixture.cc calibd_process.cc test_data.cc)
target_link_libraries(calib_test_support PUBLIC calib_proto gRPC::grpc++ protobuf::libprotobuf
  nlohmann_json::nlohmann_json
  absl::strings GTest::gtest Threads::Threads)

foreach(t api_test upload_test lifecycle_test auth_matrix_test stream_limits_test simulate_e2e_test)
  calib_test(${t} DEPS calib_test_support LABELS integration)
endforeach()
calib_test(calibration_e2e_test DEPS calib_test_support calib_stage_proto LABELS integration
  ARGS --gtest_filter=-*.LoneJobUsesMoreThanOneCore)
# The lone-job CPU test measures cores in use, so it runs with nothing beside it.
add_test(NAME job_cores_test
  COMMAND calibration_e2e_test --gtest_filter=*.LoneJobUsesMoreThanOneCore
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(job_cores_test PROPERTIES
  ENVIRONMENT "CALIBD=$<TARGET_FILE:calibd>;CALIBCTL=$<TARGET_FILE:calibctl>;CALIB_MODELS_DIR=${CALIB_MODELS_DIR}"
  LABELS integration RUN_SERIAL TRUE TIMEOUT 600)
# Multi-file robot models: create, calibrate, hostile bundles, built-in snapshots.
calib_test(model_bundle_e2e_test DEPS calib_test_support calib_test_hand LABELS integration)
# The active calibration: set, exported as .../active, its history across a restart.
calib_test(active_calibration_e2e_test DEPS calib_test_support LABELS integration)
# C3D and calibration.yaml imported through the server (ImportMocap,
# ImportManualCalibration), checked against the client-side readers.
calib_test(import_e2e_test DEPS calib_test_support calib_formats LABELS integration)
# kill -9 at seeded points of an upload and of jobs (simulates with $CALIBCTL).
calib_test(crash_recovery_test DEPS calib_test_support calib_client LABELS integration)
# calibctl report rendered by headless Chromium (skips without /usr/bin/chromium).
calib_test(report_e2e_test DEPS calib_test_support LABELS integration)

# The Python client test against a real calibd (generated stubs in build/python).
add_test(NAME python_data_plane_test
  COMMAND ${Python3_EXECUTABLE} -m unittest -v tests.python.test_data_plane
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(python_data_plane_test PROPERTIES
  ENVIRONMENT "CALIBD=$<TARGET_FILE:calibd>;CALIB_MODELS_DIR=${CALIB_MODELS_DIR};CALIB_PYTHON_STUBS=${CMAKE_BINARY_DIR}/python"
  LABELS integration TIMEOUT 300)

# The calibration flow from Python (create, watch, result vs truth, validate, export).
add_test(NAME python_calibration_test
  COMMAND ${Python3_EXECUTABLE} -m unittest -v tests.python.test_calibration
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(python_calibration_test PROPERTIES
  ENVIRONMENT "CALIBD=$<TARGET_FILE:calibd>;CALIBCTL=$<TARGET_FILE:calibctl>;CALIB_MODELS_DIR=${CALIB_MODELS_DIR};CALIB_PYTHON_STUBS=${CMAKE_BINARY_DIR}/python"
  LABELS integration TIMEOUT 300)

# calib_client's sample tables, CSV readers and batching, without a server.
add_test(NAME python_samples_test
  COMMAND ${Python3_EXECUTABLE} -m unittest -v tests.python.test_samples
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(python_samples_test PROPERTIES
  ENVIRONMENT "CALIB_PYTHON_STUBS=${CMAKE_BINARY_DIR}/python" TIMEOUT 60)

# calib_client pip-installed (offline) into a fresh venv runs the full flow;
# a --user install on Debian's python3 imports (docs/python.md).
add_test(NAME python_package_test
  COMMAND ${Python3_EXECUTABLE} -m unittest -v tests.python.test_package
  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR})
set_tests_properties(python_package_test PROPERTIES
  ENVIRONMENT "CALIBD=$<TARGET_FILE:calibd>;CALIBCTL=$<TARGET_FILE:calibctl>;CALIB_MODELS_DIR=${CALIB_MODELS_DIR};CALIB_PYTHON_STUBS=${CMAKE_BINARY_DIR}/python"
  LABELS integration TIMEOUT 600)
