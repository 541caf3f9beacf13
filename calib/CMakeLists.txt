# calib_engine: the calibration engine. No gRPC, SQLite or server code here;
# everything in it can run and be tested on in-memory data.

# tinyxml2 (MuJoCo's own XML parser) for inspecting MJCF before MuJoCo loads it.
find_package(tinyxml2 CONFIG REQUIRED GLOBAL)

add_library(calib_engine STATIC
  model.cc
  model_bundle.cc
  robot_spec.cc)
target_link_libraries(calib_engine PUBLIC
  mujoco::mujoco
  Eigen3::Eigen
  tinyxml2::tinyxml2
  OpenSSL::Crypto
  absl::flat_hash_map
  absl::flat_hash_set
  absl::function_ref
  absl::status
  absl::statusor
  absl::strings)

calib_test(model_test DEPS calib_engine Threads::Threads)

# The engine's share of the core budget, leased by jobs and parallel passes.
add_library(calib_threads STATIC thread_budget.cc)
target_link_libraries(calib_threads PUBLIC absl::synchronization Threads::Threads)
calib_test(thread_budget_test DEPS calib_threads)
calib_test(quantile_test)

# The one bridge between the wire's messages and the engine's RobotSpec.
add_library(calib_spec_proto STATIC robot_spec_proto.cc)
target_link_libraries(calib_spec_proto PUBLIC calib_engine calib_messages)
calib_test(robot_spec_proto_test DEPS calib_spec_proto)

# The session simulator's observation side (true sensors, jig, mocap): calib/sim/CMakeLists.txt.
add_subdirectory(sim)

# Model composition: the user's MJCF plus the config's markers, extensions, fingertips.
add_library(calib_compose STATIC compose.cc compose_files.cc)
target_link_libraries(calib_compose PUBLIC calib_engine absl::flat_hash_map absl::str_format)
calib_test(compose_test DEPS calib_compose calib_spec_proto)

# Test support shared by the engine's tests (the built-in hand, composed once).
add_library(calib_test_hand STATIC testing/builtin_hand.cc)
target_link_libraries(calib_test_hand PUBLIC calib_compose calib_spec_proto)
calib_test(model_bundle_test DEPS calib_test_hand)

# Sensor calibration curves and their fits; time alignment of the streams.
add_subdirectory(fit)
add_subdirectory(align)
add_subdirectory(pipeline)

# Readers of mocap files (C3D): calib/io/CMakeLists.txt.
add_subdirectory(io)

# Fuzz harnesses (MJCF loading and composition) and their corpus replay.
add_subdirectory(fuzz)

# Test utilities (truth conversions) and their tests.
add_subdirectory(testing)
