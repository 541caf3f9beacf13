// Running one calibration job: from a stored calibration row to the result
// proto. The scheduling (which job, which thread, when) is
// calibration_jobs.h's; this file only turns storage into engine input and
// engine output into the wire's CalibrationResult.
//
// Steps: parse the calibration and its robot; compose the robot's model with
// the sensor-kind overrides; load each session from storage into a
// pipeline::SessionData (batches decoded, marker and joint columns unified
// across batches); run pipeline::Calibrate with a progress callback; convert
// the result. Every failure is an absl::Status (the engine's messages pass
// through unchanged); nothing here throws or exits.
//
// Example:
//   absl::StatusOr<v1::CalibrationResult> r =
//       RunCalibrationJob(db, "models", row, [](pipeline::Stage stage, double f) { return true;
//       });
#ifndef CALIB_SERVER_CALIBRATION_RUNNER_H_
#define CALIB_SERVER_CALIBRATION_RUNNER_H_

#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/compose.h"
#include "calib/pipeline/calibrate.h"
#include "calib/pipeline/session_data.h"
#include "calib/v1/calib_service.pb.h"
#include "storage/database.h"

namespace calib::server {

// Overall progress of a job: `stage` and the fraction of the whole job done
// in [0, 1]. Returning false cancels the job.
using JobProgressFn = std::function<bool(pipeline::Stage stage, double fraction)>;

// The robot's composed model, compiled from its model snapshot in `db`
// (LoadRobotModel: for a robot from before snapshots, its built-in model in
// `models_dir` or its MJCF), with its stored config, the sensor kinds
// overridden by `options` (may be null). INVALID_ARGUMENT naming the joint
// for an override of an unknown joint.
absl::StatusOr<ComposedModel> ComposeRobot(storage::Database& db, const v1::Robot& robot,
                                           const std::string& models_dir,
                                           const v1::CalibrationOptions* options);

// One stored session as engine input. NOT_FOUND naming the session when
// absent; INTERNAL when a stored batch does not parse. The batches are read
// one at a time and only what `windows` keeps is stored (SessionWindows:
// evenly spaced chunks of a long session and the sensor samples near them;
// of a TRACKING session's frames in them an even stride of at most
// max_frames), so the memory is bounded whatever the session's length; the
// default (max_kept_s = 0, max_frames = 0) keeps everything. Calibration
// jobs pass JobSessionWindows.
absl::StatusOr<pipeline::SessionData> LoadSessionData(
    storage::Database& db, const std::string& robot_id, const std::string& session_id,
    const pipeline::SessionWindowOptions& windows = {.max_kept_s = 0});

// The windows a calibration job loads its sessions with: the defaults, the
// frames the engine's final pass takes (max_frames =
// TrackingOptions::max_fit_frames_per_session), the sensor reads at the
// clock-offset search window of the engine's defaults, or at the given
// offset when the request has one.
pipeline::SessionWindowOptions JobSessionWindows(const v1::CalibrationOptions& options);

// Checks a CreateCalibration's content against storage before it is queued:
// sessions named correctly, of this robot, existing, SEALED, at least one
// TRACKING; loop sessions with two fingertips; option values in range and
// joints known. INVALID_ARGUMENT / NOT_FOUND / FAILED_PRECONDITION naming the
// field.
absl::Status CheckCalibrationRequest(storage::Database& db, const std::string& robot_id,
                                     const v1::Robot& robot, const v1::Calibration& calibration);

// Runs the stored calibration `row` (its body is a v1::Calibration). The
// engine's parallel passes lease extra threads from `threads` (null: the
// calling thread only); the caller holds its own slot.
absl::StatusOr<v1::CalibrationResult> RunCalibrationJob(storage::Database& db,
                                                        const std::string& models_dir,
                                                        const storage::CalibrationRow& row,
                                                        const JobProgressFn& progress,
                                                        ThreadBudget* threads = nullptr);

// The summary a Calibration carries for its result.
v1::CalibrationSummary SummarizeResult(const v1::CalibrationResult& result);

// The engine's result as the wire's (calibration_result_proto.cc).
// tracking_session_names and tracking follow result.tracking.sessions.
v1::CalibrationResult ResultToProto(const pipeline::CalibrationResult& result,
                                    const ComposedModel& composed,
                                    const std::vector<std::string>& tracking_session_names,
                                    const std::vector<const pipeline::SessionData*>& tracking);

// The tracking stage's model consistency and kinematic identification as
// the wire's ModelFidelity (the `model` field ResultToProto fills):
// `composed` is the nominal model the result was computed with; the
// corrected geometry is read from tracking.kinematics->corrected.
void ModelFidelityToProto(const pipeline::TrackingResult& tracking, const ComposedModel& composed,
                          v1::ModelFidelity* out);

// One loop test's figures as the wire's.
void LoopStatsToProto(const pipeline::LoopTestStats& stats, v1::LoopTestStats* out);

// One session's loop test, manual vs new (the two evaluated on the same
// frames), with its contact error over time: the result's and the
// ValidateCalibration RPC's. `session` is the session's resource name.
void LoopTestToProto(const std::string& session, const pipeline::LoopTestStats& manual,
                     const pipeline::LoopTestStats& calibrated, v1::LoopTestResult* out);

// OK when every sensor-kind override names a sensor joint of `config` and
// is POTENTIOMETER or HALL; INVALID_ARGUMENT naming the joint otherwise.
absl::Status CheckSensorKindOverrides(const v1::CalibrationOptions& options,
                                      const v1::RobotConfig& config);

}  // namespace calib::server

#endif  // CALIB_SERVER_CALIBRATION_RUNNER_H_
