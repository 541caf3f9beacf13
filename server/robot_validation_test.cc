#include "server/robot_validation.h"

#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "calib/model.h"
#include "calib/v1/robot.pb.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace calib::server {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDegToRad = 3.14159265358979323846 / 180.0;

// Tests run from the repository root (calib_test); CALIB_MODELS_DIR overrides.
std::string ShadowHandDir() {
  const char* dir = std::getenv("CALIB_MODELS_DIR");
  return std::string(dir != nullptr && dir[0] != '\0' ? dir : "models") + "/shadow_hand";
}

void SetPoints(v1::JointSensor& sensor, std::initializer_list<std::pair<double, double>> points) {
  sensor.clear_manual_calibration();
  for (const auto& [raw, angle_deg] : points) {
    v1::CalibrationPoint* p = sensor.add_manual_calibration();
    p->set_raw(raw);
    p->set_angle_deg(angle_deg);
  }
}

void SetVec(google::protobuf::RepeatedField<double>* field, std::initializer_list<double> values) {
  field->Clear();
  for (double v : values) field->Add(v);
}

// The shipped shadow_hand model and config; each test breaks a copy of the
// config in one way and checks the code and the message.
class RobotValidationTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto model = Model::FromFile(ShadowHandDir() + "/hand.xml");
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = new Model(*std::move(model));
    auto json = ReadFileToString(ShadowHandDir() + "/robot.json");
    ASSERT_TRUE(json.ok()) << json.status();
    builtin_ = new v1::RobotConfig;
    auto parsed = google::protobuf::util::JsonStringToMessage(*json, builtin_);
    ASSERT_TRUE(parsed.ok()) << parsed.ToString();
  }
  static void TearDownTestSuite() {
    delete model_;
    delete builtin_;
  }

  void SetUp() override { config_ = *builtin_; }

  absl::Status Validate() const { return ValidateRobotConfig(config_, *model_); }

  // Expects INVALID_ARGUMENT with `substring` in the message.
  void ExpectProblem(const std::string& substring) const {
    absl::Status status = Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
    EXPECT_THAT(std::string(status.message()), HasSubstr(substring));
  }

  void ExpectOk() const {
    absl::Status status = Validate();
    EXPECT_TRUE(status.ok()) << status;
  }

  static Model* model_;
  static v1::RobotConfig* builtin_;
  v1::RobotConfig config_;
};

Model* RobotValidationTest::model_ = nullptr;
v1::RobotConfig* RobotValidationTest::builtin_ = nullptr;

// --- The shipped config --------------------------------------------------------

TEST_F(RobotValidationTest, BuiltinConfigValidates) { ExpectOk(); }

TEST_F(RobotValidationTest, BuiltinConfigCoversEveryJointWithTheRightSensorKind) {
  ASSERT_EQ(config_.sensors_size(), 24);
  EXPECT_EQ(config_.markers_size(), 25);
  EXPECT_EQ(config_.extensions_size(), 5);
  EXPECT_EQ(config_.fingertips_size(), 5);
  for (int i = 0; i < config_.sensors_size(); ++i) {
    const v1::JointSensor& sensor = config_.sensors(i);
    SCOPED_TRACE(sensor.joint());
    // Sensors are listed in model order.
    EXPECT_EQ(model_->JointId(sensor.joint()), i);
    const std::string& joint = sensor.joint();
    // Hall on the wrist and the finger knuckles (xFJ4); the thumb is all potentiometers.
    const bool hall = joint[0] == 'W' || (joint[0] != 'T' && joint.substr(2) == "J4");
    EXPECT_EQ(sensor.kind(), hall ? v1::HALL : v1::POTENTIOMETER);
    EXPECT_GE(sensor.manual_calibration_size(), 3);
    EXPECT_LE(sensor.manual_calibration_size(), 5);
    // Jig angles sit inside the joint's range; raw counts are 12-bit.
    JointRange range = model_->GetJointRange(i);
    for (const v1::CalibrationPoint& p : sensor.manual_calibration()) {
      EXPECT_GE(p.angle_deg() * kDegToRad, range.lower - 1e-9);
      EXPECT_LE(p.angle_deg() * kDegToRad, range.upper + 1e-9);
      EXPECT_GE(p.raw(), 0);
      EXPECT_LE(p.raw(), 4095);
    }
  }
}

// --- Sensors ---------------------------------------------------------------------

TEST_F(RobotValidationTest, NeedsAtLeastOneSensor) {
  config_.clear_sensors();
  ExpectProblem("config.sensors: at least one sensor is required");
}

TEST_F(RobotValidationTest, SensorJointMustExist) {
  config_.mutable_sensors(3)->set_joint("FFJ9");
  ExpectProblem("config.sensors[3] (joint \"FFJ9\"): no such joint in the model");
}

TEST_F(RobotValidationTest, SensorJointMustBeNamed) {
  config_.mutable_sensors(3)->clear_joint();
  ExpectProblem("config.sensors[3]: joint is empty");
}

TEST_F(RobotValidationTest, SensorJointMustBeHingeOrSlide) {
  auto model = Model::FromXmlString(
      "<mujoco><compiler boundmass='0.001' boundinertia='1e-7'/><worldbody>"
      "<body name='a'><joint name='ball' type='ball'/><geom size='0.01'/>"
      "<body name='b' pos='0 0 0.1'><joint name='slider' type='slide'/><geom size='0.01'/>"
      "</body></body></worldbody></mujoco>",
      "ball.xml");
  ASSERT_TRUE(model.ok()) << model.status();
  v1::RobotConfig config;
  v1::JointSensor* sensor = config.add_sensors();
  sensor->set_joint("slider");
  sensor->set_kind(v1::POTENTIOMETER);
  SetPoints(*sensor, {{0, 0}, {4095, 0.1}});
  for (int i = 0; i < 3; ++i) {
    v1::Marker* marker = config.add_markers();
    marker->set_id(absl::StrCat("m", i));
    marker->set_body("b");
    SetVec(marker->mutable_position_m(), {0, 0, 0.01 * i});
    marker->set_position_sigma_m(0.001);
  }
  EXPECT_TRUE(ValidateRobotConfig(config, *model).ok());

  sensor->set_joint("ball");
  absl::Status status = ValidateRobotConfig(config, *model);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("config.sensors[0] (joint \"ball\"): joint is a ball joint; only hinge and "
                        "slide joints can be calibrated"));
}

TEST_F(RobotValidationTest, SensorJointListedOnce) {
  config_.mutable_sensors(7)->set_joint("FFJ2");
  ExpectProblem("config.sensors[7] (joint \"FFJ2\"): joint already listed in config.sensors[4]");
}

TEST_F(RobotValidationTest, SensorKindMustBeSpecified) {
  config_.mutable_sensors(2)->set_kind(v1::SENSOR_KIND_UNSPECIFIED);
  ExpectProblem("config.sensors[2] (joint \"FFJ4\").kind: sensor kind is unspecified");
}

TEST_F(RobotValidationTest, SensorKindMustBeKnown) {
  config_.mutable_sensors(2)->set_kind(static_cast<v1::SensorKind>(7));
  ExpectProblem("config.sensors[2] (joint \"FFJ4\").kind: unknown sensor kind 7");
}

TEST_F(RobotValidationTest, TableNeedsTwoPoints) {
  SetPoints(*config_.mutable_sensors(5), {{100, 0}});
  ExpectProblem(
      "config.sensors[5] (joint \"FFJ1\").manual_calibration: has 1 point; need at least 2");
}

TEST_F(RobotValidationTest, TableValuesMustBeFinite) {
  SetPoints(*config_.mutable_sensors(5), {{100, 0}, {kNaN, 45}, {300, 90}});
  ExpectProblem("config.sensors[5] (joint \"FFJ1\").manual_calibration[1]: raw is not finite");
  SetPoints(*config_.mutable_sensors(5), {{100, 0}, {200, kInf}});
  ExpectProblem("manual_calibration[1]: angle_deg is not finite (inf)");
}

TEST_F(RobotValidationTest, TableRawWithin16Bits) {
  SetPoints(*config_.mutable_sensors(5), {{-1, 0}, {200, 45}});
  ExpectProblem("manual_calibration[0]: raw -1 is outside 0..65535");
  SetPoints(*config_.mutable_sensors(5), {{100, 0}, {70000, 45}});
  ExpectProblem("manual_calibration[1]: raw 70000 is outside 0..65535");
  SetPoints(*config_.mutable_sensors(5), {{0, 0}, {65535, 45}});
  ExpectOk();
}

TEST_F(RobotValidationTest, TableRawValuesDistinct) {
  SetPoints(*config_.mutable_sensors(5), {{300, 0}, {200, 22.5}, {300, 45}});
  ExpectProblem(
      "config.sensors[5] (joint \"FFJ1\").manual_calibration: raw 300 appears more than once ([0] "
      "and [2])");
}

TEST_F(RobotValidationTest, TableAngleMonotonicInRaw) {
  SetPoints(*config_.mutable_sensors(5), {{300, 10}, {100, 0}, {200, 22.5}});
  ExpectProblem(
      "config.sensors[5] (joint \"FFJ1\").manual_calibration: not monotonic: angle goes 0 -> 22.5 "
      "-> 10 deg as raw increases (raw 100 -> 200 -> 300)");
  // The defect seen in a real calibration.yaml (docs/formats.md §2).
  SetPoints(*config_.mutable_sensors(5), {{1162, 0}, {2612, 22.5}, {2164, 45}});
  ExpectProblem("not monotonic: angle goes 0 -> 45 -> 22.5 deg as raw increases");
}

TEST_F(RobotValidationTest, TableAngleStrictlyMonotonic) {
  SetPoints(*config_.mutable_sensors(5), {{100, 0}, {200, 45}, {300, 45}});
  ExpectProblem("not strictly monotonic: angle stays at 45 deg from raw 200 to raw 300");
}

TEST_F(RobotValidationTest, TableMayDecreaseAndBeUnsorted) {
  SetPoints(*config_.mutable_sensors(5), {{2000, 10}, {3000, 0}, {1000, 20}});
  ExpectOk();
}

// --- Markers ---------------------------------------------------------------------

TEST_F(RobotValidationTest, NeedsThreeMarkers) {
  config_.mutable_markers()->DeleteSubrange(2, config_.markers_size() - 2);
  ExpectProblem("config.markers: has 2 markers; need at least 3");
}

TEST_F(RobotValidationTest, MarkerIdNonEmptyAndUnique) {
  config_.mutable_markers(4)->clear_id();
  ExpectProblem("config.markers[4]: id is empty");
  config_ = *builtin_;
  config_.mutable_markers(4)->set_id("ff_prox");
  ExpectProblem("config.markers[4] (id \"ff_prox\"): id already used by config.markers[3]");
}

TEST_F(RobotValidationTest, MarkerC3dMapIsOneToOne) {
  config_.mutable_markers(3)->set_mocap_label("RFF1");
  config_.mutable_markers(5)->set_mocap_index(7);
  ExpectOk();
  config_.mutable_markers(4)->set_mocap_label("RFF1");
  ExpectProblem(
      "config.markers[4] (id \"ff_mid\"): mocap_label \"RFF1\" already used by config.markers[3]");
  config_ = *builtin_;
  config_.mutable_markers(2)->set_mocap_index(7);
  config_.mutable_markers(5)->set_mocap_index(7);
  ExpectProblem("mocap_index 7 already used by config.markers[2]");
  config_ = *builtin_;
  config_.mutable_markers(2)->set_mocap_index(-1);
  ExpectProblem("mocap_index is -1; need a 1-based C3D point number, or 0 for none");
}

TEST_F(RobotValidationTest, MarkerBodyMustExist) {
  config_.mutable_markers(3)->set_body("ffproximus");
  ExpectProblem("config.markers[3] (id \"ff_prox\"): no body \"ffproximus\" in the model");
  config_.mutable_markers(3)->clear_body();
  ExpectProblem(
      "config.markers[3] (id \"ff_prox\"): body is empty; set body and position_m, or "
      "extension");
}

TEST_F(RobotValidationTest, MarkerPositionHasThreeFiniteValues) {
  v1::Marker* marker = config_.mutable_markers(2);
  marker->Clear();
  marker->set_id("ff_tip");
  marker->set_body("ffdistal");
  SetVec(marker->mutable_position_m(), {0, 0.026});
  marker->set_position_sigma_m(0.002);
  ExpectProblem("config.markers[2] (id \"ff_tip\"): position_m has 2 values; need 3");
  SetVec(marker->mutable_position_m(), {0, kNaN, 0.026});
  ExpectProblem("config.markers[2] (id \"ff_tip\"): position_m[1] is not finite (nan)");
}

TEST_F(RobotValidationTest, BodyMarkerSigmaPositive) {
  config_.mutable_markers(3)->set_position_sigma_m(0);
  ExpectProblem(
      "config.markers[3] (id \"ff_prox\"): position_sigma_m is 0; need a finite value > 0");
  config_.mutable_markers(3)->set_position_sigma_m(kNaN);
  ExpectProblem("position_sigma_m is nan; need a finite value > 0");
}

TEST_F(RobotValidationTest, ExtensionMarkerHasNoBodyOrPosition) {
  config_.mutable_markers(5)->set_body("ffdistal");
  ExpectProblem("config.markers[5] (id \"ff_ext\"): sets both body and extension");
  config_ = *builtin_;
  SetVec(config_.mutable_markers(5)->mutable_position_m(), {0, 0, 0.126});
  ExpectProblem(
      "config.markers[5] (id \"ff_ext\"): position_m has 3 values but the marker is on extension "
      "\"ff_rod\"; leave it empty");
}

TEST_F(RobotValidationTest, ExtensionMarkerNamesAnExtension) {
  config_.mutable_markers(5)->set_extension("ff_stick");
  ExpectProblem(
      "config.markers[5] (id \"ff_ext\"): no extension named \"ff_stick\" in "
      "config.extensions");
}

TEST_F(RobotValidationTest, ExtensionMarkerSigmaMayBeZeroNotNegative) {
  config_.mutable_markers(5)->set_position_sigma_m(0);
  ExpectOk();
  config_.mutable_markers(5)->set_position_sigma_m(0.0005);
  ExpectOk();
  config_.mutable_markers(5)->set_position_sigma_m(-0.001);
  ExpectProblem(
      "config.markers[5] (id \"ff_ext\"): position_sigma_m is -0.001; need a finite "
      "value >= 0");
}

// --- Extensions ------------------------------------------------------------------

TEST_F(RobotValidationTest, ExtensionNameNonEmptyUniqueAndNotABody) {
  config_.mutable_extensions(1)->clear_name();
  ExpectProblem("config.extensions[1]: name is empty");
  config_ = *builtin_;
  config_.mutable_extensions(2)->set_name("ff_rod");
  ExpectProblem(
      "config.extensions[2] (name \"ff_rod\"): name already used by config.extensions[1]");
  config_ = *builtin_;
  config_.mutable_extensions(1)->set_name("ffdistal");
  config_.mutable_markers(5)->set_extension("ffdistal");
  ExpectProblem("config.extensions[1] (name \"ffdistal\"): name is also a body of the model");
}

TEST_F(RobotValidationTest, ExtensionBodyMustExist) {
  config_.mutable_extensions(1)->set_body("ffdistle");
  ExpectProblem("config.extensions[1] (name \"ff_rod\"): no body \"ffdistle\" in the model");
  config_.mutable_extensions(1)->clear_body();
  ExpectProblem("config.extensions[1] (name \"ff_rod\"): body is empty");
}

TEST_F(RobotValidationTest, ExtensionEndsHaveThreeFiniteValues) {
  SetVec(config_.mutable_extensions(1)->mutable_base_m(), {0, 0, 0.026, 0});
  ExpectProblem("config.extensions[1] (name \"ff_rod\"): base_m has 4 values; need 3");
  config_ = *builtin_;
  SetVec(config_.mutable_extensions(1)->mutable_tip_m(), {0, kInf, 0.126});
  ExpectProblem("config.extensions[1] (name \"ff_rod\"): tip_m[1] is not finite (inf)");
}

TEST_F(RobotValidationTest, ExtensionTipDiffersFromBase) {
  SetVec(config_.mutable_extensions(1)->mutable_tip_m(), {0, 0, 0.026});
  ExpectProblem("config.extensions[1] (name \"ff_rod\"): tip_m equals base_m");
}

TEST_F(RobotValidationTest, ExtensionTipSigmaPositive) {
  config_.mutable_extensions(1)->set_tip_sigma_m(0);
  ExpectProblem(
      "config.extensions[1] (name \"ff_rod\"): tip_sigma_m is 0; need a finite value > 0");
}

// --- Fingertips ------------------------------------------------------------------

TEST_F(RobotValidationTest, FingertipNameNonEmptyAndUnique) {
  config_.mutable_fingertips(0)->clear_name();
  ExpectProblem("config.fingertips[0]: name is empty");
  config_ = *builtin_;
  config_.mutable_fingertips(3)->set_name("ff");
  ExpectProblem("config.fingertips[3] (name \"ff\"): name already used by config.fingertips[1]");
}

TEST_F(RobotValidationTest, FingertipBodyMustExist) {
  config_.mutable_fingertips(0)->set_body("thumb");
  ExpectProblem("config.fingertips[0] (name \"th\"): no body \"thumb\" in the model");
}

TEST_F(RobotValidationTest, FingertipPositionHasThreeFiniteValues) {
  config_.mutable_fingertips(0)->clear_position_m();
  ExpectProblem("config.fingertips[0] (name \"th\"): position_m has 0 values; need 3");
  SetVec(config_.mutable_fingertips(0)->mutable_position_m(), {kNaN, 0, 0});
  ExpectProblem("config.fingertips[0] (name \"th\"): position_m[0] is not finite");
}

TEST_F(RobotValidationTest, FingertipRadiusFiniteNonNegative) {
  config_.mutable_fingertips(0)->set_radius_m(0);
  ExpectOk();
  config_.mutable_fingertips(0)->set_radius_m(-0.01);
  ExpectProblem("config.fingertips[0] (name \"th\"): radius_m is -0.01; need a finite value >= 0");
  config_.mutable_fingertips(0)->set_radius_m(kInf);
  ExpectProblem("radius_m is inf");
}

// --- Upload bounds ---------------------------------------------------------------

TEST_F(RobotValidationTest, RawRangeFiniteAndOrdered) {
  v1::RawRange* range = config_.mutable_sensors(2)->mutable_raw_range();
  range->set_min(0);
  range->set_max(65535);
  ExpectOk();
  range->set_max(0);
  ExpectProblem("config.sensors[2] (joint \"FFJ4\").raw_range: min 0, max 0; need finite values "
                "with min < max (unset: 0..4095)");
  range->set_max(kNaN);
  ExpectProblem("config.sensors[2] (joint \"FFJ4\").raw_range: min 0, max nan");
}

TEST_F(RobotValidationTest, MocapWorkspaceCentreAndRadius) {
  v1::MocapWorkspace* workspace = config_.mutable_mocap_workspace();
  workspace->set_radius_m(3);
  SetVec(workspace->mutable_center_m(), {1, 2, 0.5});
  ExpectOk();
  SetVec(workspace->mutable_center_m(), {1, 2});
  ExpectProblem("config.mocap_workspace: center_m has 2 values; need 3");
  SetVec(workspace->mutable_center_m(), {1, kInf, 2});
  ExpectProblem("config.mocap_workspace: center_m[1] is not finite (inf)");
  workspace->clear_center_m();
  workspace->set_radius_m(-1);
  ExpectProblem("config.mocap_workspace: radius_m is -1; need a finite value > 0");
  workspace->set_radius_m(kNaN);
  ExpectProblem("config.mocap_workspace: radius_m is nan");
}

TEST_F(RobotValidationTest, ModelToleranceMustBeInRange) {
  config_.mutable_model_tolerance()->set_axis_tilt_sigma_deg(20);
  ExpectProblem("config.model_tolerance: axis_tilt_sigma_deg is 20; need a value in [0, 10]");
  config_.mutable_model_tolerance()->set_axis_tilt_sigma_deg(0.5);
  config_.mutable_model_tolerance()->set_link_position_sigma_mm(-1);
  ExpectProblem("config.model_tolerance: link_position_sigma_mm is -1");
}

TEST_F(RobotValidationTest, TimestampBoundsFiniteAndOrdered) {
  config_.mutable_timestamp_bounds()->set_min_s(1.7e9);
  config_.mutable_timestamp_bounds()->set_max_s(1.8e9);
  ExpectOk();
  config_.mutable_timestamp_bounds()->set_max_s(1e9);
  ExpectProblem("config.timestamp_bounds: min_s 1.7e+09, max_s 1e+09; need finite values with "
                "min_s < max_s");
  // Set but empty is 0..0, not the default.
  config_.mutable_timestamp_bounds()->Clear();
  ExpectProblem("config.timestamp_bounds: min_s 0, max_s 0");
}

// --- Reporting -------------------------------------------------------------------

TEST_F(RobotValidationTest, ReportsEveryProblemInConfigOrder) {
  config_.mutable_fingertips(0)->set_radius_m(-1);
  config_.mutable_sensors(3)->set_joint("FFJ9");
  absl::Status status = Validate();
  ASSERT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message(),
            "config.sensors[3] (joint \"FFJ9\"): no such joint in the model; "
            "config.fingertips[0] (name \"th\"): radius_m is -1; need a finite value >= 0");
}

TEST_F(RobotValidationTest, CapsTheNumberOfListedProblems) {
  for (int i = 0; i < 15; ++i) config_.mutable_sensors(i)->set_kind(v1::SENSOR_KIND_UNSPECIFIED);
  absl::Status status = Validate();
  ASSERT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  const std::string message(status.message());
  EXPECT_THAT(message, AllOf(HasSubstr("config.sensors[9] "), Not(HasSubstr("config.sensors[10] ")),
                             HasSubstr("(and 5 more problems)")));
}

TEST_F(RobotValidationTest, EscapesNamesInMessages) {
  config_.mutable_sensors(3)->set_joint("FF\"J3\n");
  ExpectProblem("config.sensors[3] (joint \"FF\\\"J3\\n\"): no such joint in the model");
}

TEST_F(RobotValidationTest, CapsLongNamesInMessages) {
  config_.mutable_markers(3)->set_id(std::string(10000, 'x'));
  absl::Status status = Validate();
  EXPECT_TRUE(status.ok()) << status.message().substr(0, 200);
  config_.mutable_markers(3)->set_body(std::string(10000, 'b'));
  ExpectProblem(absl::StrCat("config.markers[3] (id \"", std::string(64, 'x'),
                             "\"... (10000 bytes)): no body \"", std::string(64, 'b'),
                             "\"... (10000 bytes) in the model"));
  EXPECT_LT(Validate().message().size(), 400u);
}

}  // namespace
}  // namespace calib::server
