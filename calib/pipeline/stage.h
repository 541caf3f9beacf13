// The closed sets a calibration reports: the stage a job is in (progress,
// stage times, the job's stored stage) and why a joint kept its manual
// calibration. One name per value, for logs, messages and the storage
// column; the wire carries the proto enums (stage_proto.h).
//
// Example:
//   std::printf("%s took %.1f s\n", StageName(Stage::kAlignment).data(), seconds);
//   std::optional<Stage> s = ParseStage(row_text);  // nullopt for an unknown name
#ifndef CALIB_CALIB_PIPELINE_STAGE_H_
#define CALIB_CALIB_PIPELINE_STAGE_H_

#include <optional>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace calib::pipeline {

// A calibration job's stages in the order it runs them. kQueued, kLoading
// and kDone belong to the job (set by the server: waiting for a worker,
// reading the stored sessions, finished); the engine (Calibrate, calibrate.h)
// runs the rest, each timed in CalibrationResult::stage_times except kPoses,
// which is the second half of the alignment solve (reported in progress,
// timed with kAlignment). A failed or cancelled job keeps the stage it
// stopped in.
enum class Stage {
  kQueued,
  kLoading,
  kTimeAlignment,  // sensor streams resampled at the mocap times, initial angles
  kAlignment,      // sites, transform and per-frame angles together
  kPoses,          // the per-frame angles of every frame the fits use
  kClockOffset,
  kSensorFit,
  kRefinement,
  kLoopClosure,
  kUncertainty,  // each final curve's 1-sigma band and zero 1-sigma
  kValidation,  // the fingertip loop test, manual vs new
  kDone,
};
inline constexpr int kNumStages = static_cast<int>(Stage::kDone) + 1;

// "queued", "loading", "time_alignment", "alignment", "poses",
// "clock_offset", "sensor_fit", "refinement", "loop_closure", "validation",
// "done": the names the storage column has always held.
absl::string_view StageName(Stage stage);
// The stage named `name` (as StageName writes it), nullopt for any other text.
std::optional<Stage> ParseStage(absl::string_view name);
// CANCELLED "calibration cancelled during <stage>": a run whose progress
// callback returned false.
absl::Status StageCancelled(Stage stage);

// A joint's outcome: fitted, or why it kept its manual calibration.
enum class JointStatus {
  kOk,
  kNotRequested,    // not among the job's requested joints (the server sets it)
  kNoSensorStream,  // no tracking session streams this joint
  kUnobserved,      // no frame gave a valid marker angle
  kFitFailed,
};

// "ok", "not_requested", "no_sensor_stream", "unobserved", "fit_failed"
// (the JSON export's `status`, docs/export.md).
absl::string_view JointStatusName(JointStatus status);
// The status named `name` (as JointStatusName writes it), nullopt otherwise.
std::optional<JointStatus> ParseJointStatus(absl::string_view name);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_STAGE_H_
