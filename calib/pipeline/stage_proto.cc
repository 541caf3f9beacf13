#include "calib/pipeline/stage_proto.h"

#include <google/protobuf/unknown_field_set.h>

#include <algorithm>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

namespace calib::pipeline {
namespace {

using google::protobuf::UnknownField;
using google::protobuf::UnknownFieldSet;

// The pre-enum field numbers (calibration.proto reserves them).
constexpr int kLegacyJointStatusField = 3;
constexpr int kLegacyStageSecondsField = 11;

UnknownFieldSet* UnknownFieldsOf(google::protobuf::Message* message) {
  return message->GetReflection()->MutableUnknownFields(message);
}

}  // namespace

// The proto enums number the stages in stage.h's order, from 1.
v1::CalibrationStage StageToProto(Stage stage) {
  return static_cast<v1::CalibrationStage>(static_cast<int>(stage) + 1);
}

std::optional<Stage> StageFromProto(v1::CalibrationStage stage) {
  const int i = static_cast<int>(stage) - 1;
  if (i < 0 || i >= kNumStages) return std::nullopt;
  return static_cast<Stage>(i);
}

v1::JointStatus JointStatusToProto(JointStatus status) {
  switch (status) {
    case JointStatus::kOk:
      return v1::JOINT_OK;
    case JointStatus::kNotRequested:
      return v1::JOINT_NOT_REQUESTED;
    case JointStatus::kNoSensorStream:
      return v1::JOINT_NO_SENSOR_STREAM;
    case JointStatus::kUnobserved:
      return v1::JOINT_UNOBSERVED;
    case JointStatus::kFitFailed:
      return v1::JOINT_FIT_FAILED;
  }
  return v1::JOINT_STATUS_UNSPECIFIED;
}

std::optional<JointStatus> JointStatusFromProto(v1::JointStatus status) {
  switch (status) {
    case v1::JOINT_OK:
      return JointStatus::kOk;
    case v1::JOINT_NOT_REQUESTED:
      return JointStatus::kNotRequested;
    case v1::JOINT_NO_SENSOR_STREAM:
      return JointStatus::kNoSensorStream;
    case v1::JOINT_UNOBSERVED:
      return JointStatus::kUnobserved;
    case v1::JOINT_FIT_FAILED:
      return JointStatus::kFitFailed;
    default:
      return std::nullopt;
  }
}

absl::string_view StageProtoName(v1::CalibrationStage stage) {
  const std::optional<Stage> s = StageFromProto(stage);
  return s.has_value() ? StageName(*s) : "unspecified";
}

absl::string_view JointStatusProtoName(v1::JointStatus status) {
  const std::optional<JointStatus> s = JointStatusFromProto(status);
  return s.has_value() ? JointStatusName(*s) : "unspecified";
}

void UpgradeStoredResult(v1::CalibrationResult* result) {
  for (v1::JointResult& j : *result->mutable_joints()) {
    UnknownFieldSet* unknown = UnknownFieldsOf(&j);
    for (int i = 0; i < unknown->field_count(); ++i) {
      const UnknownField& f = unknown->field(i);
      if (f.number() != kLegacyJointStatusField || f.type() != UnknownField::TYPE_LENGTH_DELIMITED)
        continue;
      const std::optional<JointStatus> status = ParseJointStatus(f.length_delimited());
      if (j.joint_status() == v1::JOINT_STATUS_UNSPECIFIED && status.has_value()) {
        j.set_joint_status(JointStatusToProto(*status));
      }
    }
    unknown->DeleteByNumber(kLegacyJointStatusField);
  }

  // Map entries: key = field 1 (the stage name), value = field 2 (a double).
  UnknownFieldSet* unknown = UnknownFieldsOf(result);
  std::vector<std::pair<Stage, double>> times;
  for (int i = 0; i < unknown->field_count(); ++i) {
    const UnknownField& f = unknown->field(i);
    if (f.number() != kLegacyStageSecondsField || f.type() != UnknownField::TYPE_LENGTH_DELIMITED)
      continue;
    UnknownFieldSet entry;
    if (!entry.ParseFromString(f.length_delimited())) continue;
    std::optional<Stage> stage;
    std::optional<double> seconds;
    for (int e = 0; e < entry.field_count(); ++e) {
      const UnknownField& g = entry.field(e);
      if (g.number() == 1 && g.type() == UnknownField::TYPE_LENGTH_DELIMITED) {
        stage = ParseStage(g.length_delimited());
      } else if (g.number() == 2 && g.type() == UnknownField::TYPE_FIXED64) {
        const uint64_t bits = g.fixed64();
        double value;
        std::memcpy(&value, &bits, sizeof value);
        seconds = value;
      }
    }
    if (stage.has_value()) times.emplace_back(*stage, seconds.value_or(0.0));
  }
  unknown->DeleteByNumber(kLegacyStageSecondsField);
  if (result->stage_times_size() > 0) return;
  // A map has no order; the stages ran in enum order.
  std::sort(times.begin(), times.end());
  for (const auto& [stage, seconds] : times) {
    v1::StageTime* t = result->add_stage_times();
    t->set_stage(StageToProto(stage));
    t->set_seconds(seconds);
  }
}

}  // namespace calib::pipeline
