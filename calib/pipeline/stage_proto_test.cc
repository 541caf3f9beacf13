#include "calib/pipeline/stage_proto.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cstring>
#include <string>

namespace calib::pipeline {
namespace {

std::string Upper(absl::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

// Each stage's wire value is the proto enum value of the same name, and its
// name reads back: a stage added to one enum and not the other fails here.
TEST(StageProtoTest, EveryStageRoundTripsByNameAndOnTheWire) {
  for (int i = 0; i < kNumStages; ++i) {
    const Stage stage = static_cast<Stage>(i);
    EXPECT_EQ(ParseStage(StageName(stage)), stage);
    EXPECT_EQ(v1::CalibrationStage_Name(StageToProto(stage)), "STAGE_" + Upper(StageName(stage)));
    EXPECT_EQ(StageFromProto(StageToProto(stage)), stage);
  }
  EXPECT_EQ(v1::CalibrationStage_ARRAYSIZE, kNumStages + 1);
  EXPECT_EQ(StageFromProto(v1::CALIBRATION_STAGE_UNSPECIFIED), std::nullopt);
  EXPECT_EQ(StageProtoName(v1::CALIBRATION_STAGE_UNSPECIFIED), "unspecified");
  EXPECT_EQ(ParseStage("Alignment"), std::nullopt);
  EXPECT_EQ(ParseStage(""), std::nullopt);
}

TEST(StageProtoTest, EveryJointStatusRoundTripsByNameAndOnTheWire) {
  for (JointStatus s : {JointStatus::kOk, JointStatus::kNotRequested, JointStatus::kNoSensorStream,
                        JointStatus::kUnobserved, JointStatus::kFitFailed}) {
    EXPECT_EQ(ParseJointStatus(JointStatusName(s)), s);
    EXPECT_EQ(v1::JointStatus_Name(JointStatusToProto(s)), "JOINT_" + Upper(JointStatusName(s)));
    EXPECT_EQ(JointStatusFromProto(JointStatusToProto(s)), s);
  }
  EXPECT_EQ(JointStatusFromProto(v1::JOINT_STATUS_UNSPECIFIED), std::nullopt);
  EXPECT_EQ(ParseJointStatus("OK"), std::nullopt);
}

// A result as calibd stored it before the enums: `status = 3` strings and a
// `stage_seconds = 11` map, built from raw wire fields.
std::string LegacyResultBytes() {
  v1::CalibrationResult legacy;
  v1::JointResult* fitted = legacy.add_joints();
  fitted->set_joint("FFJ3");
  fitted->GetReflection()->MutableUnknownFields(fitted)->AddLengthDelimited(3, "ok");
  v1::JointResult* kept = legacy.add_joints();
  kept->set_joint("LFJ5");
  kept->GetReflection()->MutableUnknownFields(kept)->AddLengthDelimited(3, "unobserved");
  for (const auto& [name, seconds] : {std::pair<const char*, double>{"sensor_fit", 1.25},
                                      {"alignment", 5.5},
                                      {"no_such_stage", 9.0}}) {
    google::protobuf::UnknownFieldSet entry;
    entry.AddLengthDelimited(1, name);
    uint64_t bits;
    std::memcpy(&bits, &seconds, sizeof bits);
    entry.AddFixed64(2, bits);
    std::string bytes;
    EXPECT_TRUE(entry.SerializeToString(&bytes));
    legacy.GetReflection()->MutableUnknownFields(&legacy)->AddLengthDelimited(11, bytes);
  }
  return legacy.SerializeAsString();
}

TEST(StageProtoTest, AStoredPreEnumResultReadsIntoTheEnums) {
  v1::CalibrationResult r;
  ASSERT_TRUE(r.ParseFromString(LegacyResultBytes()));
  EXPECT_EQ(r.joints(0).joint_status(), v1::JOINT_STATUS_UNSPECIFIED);  // the control
  UpgradeStoredResult(&r);
  EXPECT_EQ(r.joints(0).joint_status(), v1::JOINT_OK);
  EXPECT_EQ(r.joints(1).joint_status(), v1::JOINT_UNOBSERVED);
  ASSERT_EQ(r.stage_times_size(), 2);  // the unknown name is dropped
  EXPECT_EQ(r.stage_times(0).stage(), v1::STAGE_ALIGNMENT);
  EXPECT_EQ(r.stage_times(0).seconds(), 5.5);
  EXPECT_EQ(r.stage_times(1).stage(), v1::STAGE_SENSOR_FIT);
  EXPECT_EQ(r.stage_times(1).seconds(), 1.25);
  EXPECT_EQ(r.GetReflection()->GetUnknownFields(r).field_count(), 0);
  EXPECT_EQ(r.joints(0).GetReflection()->GetUnknownFields(r.joints(0)).field_count(), 0);
}

TEST(StageProtoTest, ACurrentResultIsLeftAsItIs) {
  v1::CalibrationResult r;
  r.add_joints()->set_joint_status(v1::JOINT_FIT_FAILED);
  v1::StageTime* t = r.add_stage_times();
  t->set_stage(v1::STAGE_VALIDATION);
  t->set_seconds(0.5);
  const std::string before = r.SerializeAsString();
  UpgradeStoredResult(&r);
  EXPECT_EQ(r.SerializeAsString(), before);
}

}  // namespace
}  // namespace calib::pipeline
