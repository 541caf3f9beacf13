# calib/sim: the session simulator (engine side: no gRPC, SQLite or server).
# Shared file: append only.

# True sensors, the simulated jig calibration, the mocap observation model
# and the clocks.
add_library(calib_sim_obs STATIC sensors.cc jig.cc mocap.cc)
target_link_libraries(calib_sim_obs PUBLIC
  calib_engine
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)
calib_test(mocap_test DEPS calib_sim_obs calib_spec_proto)

# Simulated joint motion: tracking trajectories and loop-closure motions
# (calib/sim/motion.h, calib/sim/loop_closure.h).
add_library(calib_sim_motion STATIC motion.cc loop_closure.cc)
target_link_libraries(calib_sim_motion PUBLIC
  calib_compose
  Eigen3::Eigen
  absl::status
  absl::statusor
  absl::strings
  absl::str_format)
calib_test(motion_test DEPS calib_sim_motion calib_test_hand)
calib_test(loop_closure_test DEPS calib_sim_motion calib_test_hand)

# The simulator: motion and observation chained into sessions with their
# truth record (calib/sim/simulator.h).
add_library(calib_sim STATIC simulator.cc)
target_link_libraries(calib_sim PUBLIC calib_sim_motion calib_sim_obs nlohmann_json::nlohmann_json)
calib_test(simulator_test DEPS calib_sim calib_test_hand)

# These two use the composed built-in hand and its joint ranges.
calib_test(sensors_test DEPS calib_sim calib_test_hand)
calib_test(jig_test DEPS calib_sim calib_test_hand)

# Model error: the true hand's kinematics differ from the nominal MJCF
# (calib/sim/model_error.h); the simulator builds its sessions on it.
add_library(calib_sim_model_error STATIC model_error.cc)
target_link_libraries(calib_sim_model_error PUBLIC
  calib_compose
  Eigen3::Eigen
  absl::flat_hash_set
  absl::status
  absl::statusor
  absl::str_format)
target_link_libraries(calib_sim PUBLIC calib_sim_model_error)
calib_test(model_error_test DEPS calib_sim_model_error calib_test_hand)
