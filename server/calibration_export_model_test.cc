// The model-fidelity exports: the corrected MJCF (geometry, byte
// preservation, refusals) and the JSON's "model_fidelity".
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "calib/check.h"
#include "calib/model.h"
#include "calib/pipeline/kinematic_corrections.h"
#include "calib/pipeline/tracking_solve.h"
#include "calib/testing/builtin_hand.h"
#include "server/calibration_export.h"
#include "server/calibration_runner.h"

namespace calib::server {
namespace {

using ::testing::HasSubstr;

std::string HandMjcf() {
  absl::StatusOr<std::string> text =
      ReadFileToString(calib::testing::ModelsDir() + "/shadow_hand/hand.xml");
  CALIB_CHECK(text.ok()) << text.status();
  return *text;
}

v1::Robot HandRobot() {
  v1::Robot robot;
  robot.set_name("robots/hand-1");
  robot.set_builtin_model("shadow_hand");
  return robot;
}

// The built-in hand corrected in C++ with deterministic non-zero values for
// every default parameter (tilts and body shifts), plus one axis shift, and
// the result proto ResultToProto would carry for it.
struct CorrectedHand {
  pipeline::KinematicParameters params;
  Eigen::VectorXd values;
  std::shared_ptr<const ComposedModel> corrected;
  v1::CalibrationResult result;
};

CorrectedHand MakeCorrectedHand() {
  const ComposedModel& hand = calib::testing::BuiltinHand();
  CorrectedHand out;
  out.params = pipeline::DefaultKinematicParameters(hand, {});
  // FFJ3's anchor moved perpendicular to its axis (+x): along local y.
  pipeline::KinematicParameter shift;
  shift.joint = hand.spec.SensorIndex("FFJ3");
  shift.kind = pipeline::KinematicParameterKind::kAxisShift;
  shift.direction = Eigen::Vector3d::UnitY();
  shift.prior_sigma = 0.0005;
  out.params.push_back(shift);
  const int n = static_cast<int>(out.params.size());
  out.values.resize(n);
  for (int i = 0; i < n; ++i) out.values[i] = 1.5 * out.params[i].prior_sigma * std::sin(1.3 * i + 0.4);
  absl::StatusOr<ComposedModel> corrected = pipeline::CorrectedModel(hand, out.params, out.values);
  CALIB_CHECK(corrected.ok()) << corrected.status();
  out.corrected = std::make_shared<const ComposedModel>(*std::move(corrected));

  pipeline::TrackingResult tracking;
  tracking.consistency.mismatch = true;
  tracking.consistency.bodies.push_back({.body = 1, .name = "ffmiddle", .markers = {0}, .chi2 = 900,
                                         .dof = 300, .ratio = 3, .excess = 2, .excess_sigma = 0.1,
                                         .mismatch = true});
  pipeline::KinematicEstimate k;
  k.params = out.params;
  k.values = out.values;
  k.unprojected_values = 2 * out.values;
  k.analysis.posterior_sigma = Eigen::VectorXd::Constant(n, 1e-4);
  k.analysis.data_sigma = Eigen::VectorXd::Constant(n, 2e-4);
  k.analysis.identified.assign(n, 0);
  k.analysis.identified[0] = 1;
  k.analysis.identified_rank = n / 2;
  k.corrected = out.corrected;
  tracking.kinematics = std::move(k);
  tracking.corrected_consistency = pipeline::ModelConsistency{};
  out.result.set_name("robots/hand-1/calibrations/c1");
  ModelFidelityToProto(tracking, hand, out.result.mutable_model());
  return out;
}

void Set3(google::protobuf::RepeatedField<double>* out, const std::vector<double>& v) {
  out->Assign(v.begin(), v.end());
}

ComposedModel Recompose(const std::string& mjcf) {
  absl::StatusOr<ComposedModel> c =
      ComposeModel(mjcf, calib::testing::BuiltinHand().spec, {.source_name = "exported"});
  CALIB_CHECK(c.ok()) << c.status();
  return *std::move(c);
}

TEST(ModelFidelityToProto, CarriesCorrectionsAndGeometry) {
  const CorrectedHand c = MakeCorrectedHand();
  const v1::ModelFidelity& m = c.result.model();
  EXPECT_TRUE(m.identification_ran());
  ASSERT_EQ(m.corrections_size(), static_cast<int>(c.params.size()));
  EXPECT_EQ(m.identified_rank(), m.corrections_size() / 2);
  const v1::KinematicCorrection& first = m.corrections(0);
  EXPECT_EQ(first.kind(), v1::AXIS_TILT);
  EXPECT_EQ(first.unit(), v1::DEG);
  EXPECT_NEAR(first.value(), c.values[0] * 180 / M_PI, 1e-12);
  EXPECT_TRUE(first.identified());
  const v1::KinematicCorrection& last = m.corrections(m.corrections_size() - 1);
  EXPECT_EQ(last.kind(), v1::AXIS_SHIFT);
  EXPECT_EQ(last.name(), "FFJ3 axis shift 1");
  EXPECT_EQ(last.unit(), v1::MM);
  EXPECT_NEAR(last.value(), c.values[c.values.size() - 1] * 1e3, 1e-12);
  // One body per moving body, one joint per hinge sensor joint.
  EXPECT_GT(m.bodies_size(), 15);
  EXPECT_EQ(m.joints_size(), calib::testing::BuiltinHand().num_sensors());
  ASSERT_EQ(m.nominal().bodies_size(), 1);
  EXPECT_EQ(m.nominal().bodies(0).markers(0), calib::testing::BuiltinHand().spec.markers[0].id);
}

TEST(ExportCorrectedMjcf, GeometryIsTheStoredCorrectedGeometry) {
  const CorrectedHand c = MakeCorrectedHand();
  absl::StatusOr<std::string> mjcf = ExportCorrectedMjcf(c.result, HandMjcf(), HandRobot());
  ASSERT_TRUE(mjcf.ok()) << mjcf.status();
  const ComposedModel exported = Recompose(*mjcf);
  const mjModel& e = exported.model.mj();
  const mjModel& nominal = calib::testing::BuiltinHand().model.mj();
  ASSERT_EQ(e.nbody, nominal.nbody);
  ASSERT_EQ(e.njnt, nominal.njnt);
  std::vector<bool> body_done(e.nbody), joint_done(e.njnt);
  for (const v1::CorrectedBody& b : c.result.model().bodies()) {
    const int id = mj_name2id(&e, mjOBJ_BODY, b.body().c_str());
    ASSERT_GE(id, 0) << b.body();
    // Exact: the file's numbers read back as the stored doubles.
    for (int a = 0; a < 3; ++a) EXPECT_EQ(e.body_pos[3 * id + a], b.pos_m(a)) << b.body();
    body_done[id] = true;
  }
  bool any_anchor_moved = false;
  for (const v1::CorrectedJoint& j : c.result.model().joints()) {
    const int id = mj_name2id(&e, mjOBJ_JOINT, j.joint().c_str());
    ASSERT_GE(id, 0) << j.joint();
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(e.jnt_axis[3 * id + a], j.axis(a), 1e-9) << j.joint();
      EXPECT_NEAR(e.jnt_pos[3 * id + a], j.pos_m(a), 1e-9) << j.joint();
      any_anchor_moved |= j.pos_m(a) != j.nominal_pos_m(a);
    }
    joint_done[id] = true;
  }
  EXPECT_TRUE(any_anchor_moved);  // the FFJ3 axis shift reached the file
  // Everything else exactly as compiled from the original.
  for (int b = 0; b < e.nbody; ++b) {
    for (int a = 0; a < 3 && !body_done[b]; ++a) EXPECT_EQ(e.body_pos[3 * b + a], nominal.body_pos[3 * b + a]) << b;
    for (int a = 0; a < 4; ++a) EXPECT_EQ(e.body_quat[4 * b + a], nominal.body_quat[4 * b + a]) << b;
  }
  for (int j = 0; j < e.njnt; ++j) {
    for (int a = 0; a < 3 && !joint_done[j]; ++a) {
      EXPECT_EQ(e.jnt_axis[3 * j + a], nominal.jnt_axis[3 * j + a]) << j;
      EXPECT_EQ(e.jnt_pos[3 * j + a], nominal.jnt_pos[3 * j + a]) << j;
    }
    EXPECT_EQ(e.jnt_range[2 * j], nominal.jnt_range[2 * j]) << j;
    EXPECT_EQ(e.jnt_range[2 * j + 1], nominal.jnt_range[2 * j + 1]) << j;
  }
}

// The exported file reproduces the C++ corrected model's marker predictions;
// the nominal model (the control) does not.
TEST(ExportCorrectedMjcf, ReproducesTheCorrectedModelsMarkers) {
  const CorrectedHand c = MakeCorrectedHand();
  absl::StatusOr<std::string> mjcf = ExportCorrectedMjcf(c.result, HandMjcf(), HandRobot());
  ASSERT_TRUE(mjcf.ok()) << mjcf.status();
  const ComposedModel exported = Recompose(*mjcf);
  const ComposedModel& nominal = calib::testing::BuiltinHand();
  auto d_exported = exported.model.MakeData();
  auto d_corrected = c.corrected->model.MakeData();
  auto d_nominal = nominal.model.MakeData();
  ASSERT_TRUE(d_exported.ok() && d_corrected.ok() && d_nominal.ok());
  const std::vector<Eigen::Vector3d> sites = nominal.MeasuredMarkerPositions();
  std::mt19937 rng(13);
  double worst = 0, nominal_min = 1e9;
  for (int pose = 0; pose < 5; ++pose) {
    Eigen::VectorXd q(nominal.num_sensors());
    for (int k = 0; k < q.size(); ++k) {
      const JointRange r = nominal.model.GetJointRange(nominal.sensor_joint_ids[k]);
      q[k] = std::uniform_real_distribution<double>(r.lower, r.upper)(rng);
    }
    Eigen::Matrix3Xd x_e, x_c, x_n;
    exported.MarkerPositions(q, sites, d_exported->get(), &x_e);
    c.corrected->MarkerPositions(q, sites, d_corrected->get(), &x_c);
    nominal.MarkerPositions(q, sites, d_nominal->get(), &x_n);
    worst = std::max(worst, (x_e - x_c).colwise().norm().maxCoeff());
    nominal_min = std::min(nominal_min, (x_n - x_c).colwise().norm().maxCoeff());
  }
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(nominal_min, 1e-4);  // the corrections matter at every pose
}

// Only the corrected attributes change: every other line is the original's.
TEST(ExportCorrectedMjcf, KeepsEverythingElseByteForByte) {
  const CorrectedHand c = MakeCorrectedHand();
  const std::string original = HandMjcf();
  absl::StatusOr<std::string> mjcf = ExportCorrectedMjcf(c.result, original, HandRobot());
  ASSERT_TRUE(mjcf.ok()) << mjcf.status();
  // Drop the header comment (the only added lines: just before <mujoco>).
  const size_t header = mjcf->find("<!-- Corrected by calib");
  ASSERT_NE(header, std::string::npos);
  const size_t header_end = mjcf->find("-->\n", header) + 4;
  EXPECT_LE(header_end, mjcf->find("<mujoco"));
  const std::string body = mjcf->substr(0, header) + mjcf->substr(header_end);
  const std::vector<std::string> a = absl::StrSplit(original, '\n');
  const std::vector<std::string> b = absl::StrSplit(body, '\n');
  ASSERT_EQ(a.size(), b.size());
  int changed = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i] == b[i]) continue;
    ++changed;
    EXPECT_TRUE(absl::StrContains(b[i], "<body") || absl::StrContains(b[i], "<joint")) << b[i];
  }
  EXPECT_GT(changed, 0);
  EXPECT_LE(changed, c.result.model().bodies_size() + c.result.model().joints_size());
}

TEST(ExportCorrectedMjcf, WithoutIdentificationTheMjcfIsUnchangedButForAComment) {
  v1::CalibrationResult result;
  result.mutable_model()->mutable_nominal()->set_mismatch(false);
  const std::string original = HandMjcf();
  absl::StatusOr<std::string> mjcf = ExportCorrectedMjcf(result, original, HandRobot());
  ASSERT_TRUE(mjcf.ok()) << mjcf.status();
  EXPECT_THAT(*mjcf, HasSubstr("No kinematic identification ran"));
  const size_t header = mjcf->find("<!-- Corrected by calib");
  const size_t header_end = mjcf->find("-->\n", header) + 4;
  EXPECT_EQ(mjcf->substr(0, header) + mjcf->substr(header_end), original);
}

TEST(ExportCorrectedMjcf, RefusesGlobalCoordinatesIncludesAndOtherModels) {
  const CorrectedHand c = MakeCorrectedHand();
  const std::string original = HandMjcf();
  absl::StatusOr<std::string> global = ExportCorrectedMjcf(
      c.result,
      absl::StrReplaceAll(original, {{"<compiler angle=", "<compiler coordinate=\"global\" angle="}}),
      HandRobot());
  EXPECT_EQ(global.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(global.status().message(), HasSubstr("coordinate=\"global\""));

  absl::StatusOr<std::string> include = ExportCorrectedMjcf(
      c.result, absl::StrReplaceAll(original, {{"<option ", "<include file=\"x.xml\"/><option "}}),
      HandRobot());
  EXPECT_EQ(include.status().code(), absl::StatusCode::kFailedPrecondition);

  absl::StatusOr<std::string> renamed = ExportCorrectedMjcf(
      c.result, absl::StrReplaceAll(original, {{"name=\"MFJ2\"", "name=\"MFJ2x\""}}), HandRobot());
  EXPECT_EQ(renamed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(renamed.status().message(), HasSubstr("MFJ2"));

  absl::StatusOr<std::string> malformed =
      ExportCorrectedMjcf(c.result, original.substr(0, original.size() / 2), HandRobot());
  EXPECT_EQ(malformed.status().code(), absl::StatusCode::kInvalidArgument);

  v1::CalibrationResult bad = c.result;
  bad.mutable_model()->mutable_joints(0)->mutable_axis()->Set(0, NAN);
  EXPECT_EQ(ExportCorrectedMjcf(bad, original, HandRobot()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// The text scanner against markup tinyxml2 handles: comments and CDATA
// holding tags, '>' inside attribute values, single quotes, default classes.
TEST(ExportCorrectedMjcf, EditsTheRightTagsInTrickyMarkup) {
  const std::string mjcf = R"(<?xml version="1.0"?>
<!-- <body name="b1" pos="9 9 9"><joint name="j1"/></body> -->
<mujoco model='tricky'>
  <default><joint axis="0 0 1"/><default class="c"><joint axis="0 1 0"/></default></default>
  <custom><text name="note" data="a > b, <![CDATA[ not markup ]]> ok"/></custom>
  <worldbody>
    <body name='b1' pos='0 0 0.1'>
      <geom type="sphere" size="0.01"/>
      <joint name='j1' class="c" type="hinge"
             limited="true" range="-1 1"/>
      <body name="b2"><joint name="j2" type="hinge"/><geom type="sphere" size="0.01"/></body>
    </body>
  </worldbody>
</mujoco>
)";
  v1::CalibrationResult result;
  v1::ModelFidelity* m = result.mutable_model();
  m->set_identification_ran(true);
  v1::CorrectedBody* b = m->add_bodies();
  b->set_body("b1");
  b->set_joint("j1");
  Set3(b->mutable_pos_m(), {0.001, -0.002, 0.1003});
  Set3(b->mutable_nominal_pos_m(), {0, 0, 0.1});
  v1::CorrectedJoint* j = m->add_joints();
  j->set_joint("j1");
  Set3(j->mutable_axis(), {0.01, 0.99994999875, 0});
  Set3(j->mutable_pos_m(), {0, 0, 0});
  Set3(j->mutable_nominal_pos_m(), {0, 0, 0});
  absl::StatusOr<std::string> out = ExportCorrectedMjcf(result, mjcf, HandRobot());
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_THAT(*out, HasSubstr("<body name='b1' pos='0.001 -0.002 0.1003'>"));
  EXPECT_THAT(*out, HasSubstr("<joint name='j1' class=\"c\" type=\"hinge\"\n             limited=\"true\" range=\"-1 1\" axis=\"0.01 0.99994999875 0\"/>"));
  EXPECT_THAT(*out, HasSubstr("<!-- <body name=\"b1\" pos=\"9 9 9\">"));  // comment untouched
  absl::StatusOr<Model> model = Model::FromXmlString(*out, "tricky");
  ASSERT_TRUE(model.ok()) << model.status();
  const mjModel& e = model->mj();
  const int j1 = mj_name2id(&e, mjOBJ_JOINT, "j1"), j2 = mj_name2id(&e, mjOBJ_JOINT, "j2");
  const int b1 = mj_name2id(&e, mjOBJ_BODY, "b1");
  EXPECT_NEAR(e.body_pos[3 * b1], 0.001, 1e-12);
  EXPECT_NEAR(e.body_pos[3 * b1 + 2], 0.1003, 1e-12);
  EXPECT_NEAR(e.jnt_axis[3 * j1], 0.01, 1e-9);
  EXPECT_NEAR(e.jnt_axis[3 * j1 + 1], 0.99994999875, 1e-9);
  EXPECT_EQ(e.jnt_axis[3 * j2 + 2], 1);  // untouched: its default class's axis

  // A body whose nominal position is not the document's: another model.
  b->mutable_nominal_pos_m()->Set(2, 0.2);
  EXPECT_EQ(ExportCorrectedMjcf(result, mjcf, HandRobot()).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(ExportJson, CarriesModelFidelity) {
  const CorrectedHand c = MakeCorrectedHand();
  absl::StatusOr<std::string> json = ExportJson(c.result, HandRobot());
  ASSERT_TRUE(json.ok()) << json.status();
  const nlohmann::json doc = nlohmann::json::parse(*json);
  const nlohmann::json& m = doc["model_fidelity"];
  EXPECT_EQ(m["identification_ran"], true);
  EXPECT_EQ(m["nominal"]["mismatch"], true);
  EXPECT_EQ(m["nominal"]["bodies"][0]["body"], "ffmiddle");
  EXPECT_EQ(m["parameters"], c.result.model().corrections_size());
  ASSERT_EQ(m["corrections"].size(), c.params.size());
  EXPECT_EQ(m["corrections"][0]["kind"], "AXIS_TILT");
  EXPECT_EQ(m["corrections"][0]["unit"], "DEG");
  EXPECT_EQ(m["corrections"][0]["value"].get<double>(), c.result.model().corrections(0).value());
  EXPECT_EQ(m["corrections"][0]["identified"], true);
  EXPECT_EQ(m["bodies"].size(), c.result.model().bodies_size());
  EXPECT_EQ(m["joints"][0]["axis"].size(), 3u);

  v1::CalibrationResult none;
  absl::StatusOr<std::string> plain = ExportJson(none, HandRobot());
  ASSERT_TRUE(plain.ok()) << plain.status();
  const nlohmann::json p = nlohmann::json::parse(*plain);
  EXPECT_EQ(p["model_fidelity"]["identification_ran"], false);
  EXPECT_TRUE(p["model_fidelity"]["corrected"].is_null());
}

}  // namespace
}  // namespace calib::server
