// Stage and JointStatus (stage.h) on the wire: calib.v1.CalibrationStage and
// calib.v1.JointStatus, one conversion each way, plus the reading of results
// stored before those enums existed.
//
// Example:
//   c.set_current_stage(StageToProto(row.stage));
//   std::printf("%s\n", StageName(StageFromProto(c.current_stage())).data());
#ifndef CALIB_CALIB_PIPELINE_STAGE_PROTO_H_
#define CALIB_CALIB_PIPELINE_STAGE_PROTO_H_

#include <optional>

#include "calib/pipeline/stage.h"
#include "calib/v1/calibration.pb.h"

namespace calib::pipeline {

v1::CalibrationStage StageToProto(Stage stage);
// nullopt for CALIBRATION_STAGE_UNSPECIFIED (or a value this build does not know).
std::optional<Stage> StageFromProto(v1::CalibrationStage stage);

v1::JointStatus JointStatusToProto(JointStatus status);
std::optional<JointStatus> JointStatusFromProto(v1::JointStatus status);

// The name of a wire stage for display: StageName, or "unspecified".
absl::string_view StageProtoName(v1::CalibrationStage stage);
// The name of a wire status for display: JointStatusName, or "unspecified".
absl::string_view JointStatusProtoName(v1::JointStatus status);

// A result stored before the enums carried its joints' status as a string
// (JointResult field 3) and its stage times as a map by stage name
// (CalibrationResult field 11); both now parse as unknown fields. Moves them
// into joint_status and stage_times (where those are unset) and drops them;
// a result without them is left as it is.
void UpgradeStoredResult(v1::CalibrationResult* result);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_STAGE_PROTO_H_
