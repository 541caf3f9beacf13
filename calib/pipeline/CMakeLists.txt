# Stages and joint statuses (stage.h), and their wire form (stage_proto.h):
# small, so storage and calibctl can name them without the engine.
add_library(calib_stage STATIC stage.cc)
target_link_libraries(calib_stage PUBLIC absl::status absl::strings)
add_library(calib_stage_proto STATIC stage_proto.cc)
target_link_libraries(calib_stage_proto PUBLIC calib_stage calib_messages)
calib_test(stage_proto_test DEPS calib_stage_proto)

# calib/pipeline: the paper's calibration pipeline (issue 4) on in-memory
# sessions: kinematics, per-frame pose solves, site/transform estimation,
# loop closure, sensor fits, the loop test.
add_library(calib_pipeline STATIC
  session_data.cc
  joint_calibration.cc
  hand_kinematics.cc
  kinematic_corrections.cc
  kinematic_identifiability.cc
  model_consistency.cc
  model_mismatch.cc
  pose_solver.cc
  bundle_adjust.cc
  bundle_frame_step.cc
  kabsch.cc
  tracking_solve.cc
  direct_refine.cc
  gross_outliers.cc
  uncertainty.cc)
target_link_libraries(calib_pipeline PUBLIC
  calib_threads
  calib_stage
  calib_compose
  calib_fit
  calib_align
  absl::flat_hash_set
  absl::status
  absl::statusor
  absl::str_format)

# Simulator output as pipeline input, for tests and benchmarks.
add_library(calib_test_sessions STATIC ${CMAKE_SOURCE_DIR}/calib/testing/simulated_session.cc
  ${CMAKE_SOURCE_DIR}/calib/testing/kinematic_truth.cc)
target_link_libraries(calib_test_sessions PUBLIC calib_pipeline calib_sim calib_test_hand)

calib_test(hand_kinematics_test DEPS calib_pipeline calib_test_hand)
calib_test(kinematic_corrections_test DEPS calib_pipeline calib_test_hand)
calib_test(bundle_adjust_test DEPS calib_pipeline calib_test_hand)
calib_test(tracking_solve_test DEPS calib_test_sessions)
calib_test(gross_outliers_test DEPS calib_pipeline)
calib_test(session_data_test DEPS calib_pipeline)

# Loop closure (III-C) and the fingertip loop test (IV-A).
add_subdirectory(loop)

# The whole pipeline.
add_library(calib_calibrate STATIC calibrate.cc calibrate_stages.cc calibrate_stages_after_fit.cc)
target_link_libraries(calib_calibrate PUBLIC calib_loop calib_pipeline)
calib_test(calibrate_test DEPS calib_calibrate calib_test_sessions)
calib_test(uncertainty_test DEPS calib_calibrate calib_test_sessions)
calib_test(calibrate_model_error_test DEPS calib_calibrate calib_test_sessions)
