#include "calib/pipeline/stage.h"

#include "absl/strings/str_cat.h"

namespace calib::pipeline {

absl::string_view StageName(Stage stage) {
  switch (stage) {
    case Stage::kQueued:
      return "queued";
    case Stage::kLoading:
      return "loading";
    case Stage::kTimeAlignment:
      return "time_alignment";
    case Stage::kAlignment:
      return "alignment";
    case Stage::kPoses:
      return "poses";
    case Stage::kClockOffset:
      return "clock_offset";
    case Stage::kSensorFit:
      return "sensor_fit";
    case Stage::kRefinement:
      return "refinement";
    case Stage::kLoopClosure:
      return "loop_closure";
    case Stage::kUncertainty:
      return "uncertainty";
    case Stage::kValidation:
      return "validation";
    case Stage::kDone:
      return "done";
  }
  return "unknown";
}

std::optional<Stage> ParseStage(absl::string_view name) {
  for (int i = 0; i < kNumStages; ++i) {
    const Stage stage = static_cast<Stage>(i);
    if (StageName(stage) == name) return stage;
  }
  return std::nullopt;
}

absl::Status StageCancelled(Stage stage) {
  return absl::CancelledError(absl::StrCat("calibration cancelled during ", StageName(stage)));
}

absl::string_view JointStatusName(JointStatus status) {
  switch (status) {
    case JointStatus::kOk:
      return "ok";
    case JointStatus::kNotRequested:
      return "not_requested";
    case JointStatus::kNoSensorStream:
      return "no_sensor_stream";
    case JointStatus::kUnobserved:
      return "unobserved";
    case JointStatus::kFitFailed:
      return "fit_failed";
  }
  return "unknown";
}

std::optional<JointStatus> ParseJointStatus(absl::string_view name) {
  for (JointStatus status :
       {JointStatus::kOk, JointStatus::kNotRequested, JointStatus::kNoSensorStream,
        JointStatus::kUnobserved, JointStatus::kFitFailed}) {
    if (JointStatusName(status) == name) return status;
  }
  return std::nullopt;
}

}  // namespace calib::pipeline
