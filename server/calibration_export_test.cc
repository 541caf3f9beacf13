#include "server/calibration_export.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "calib/fit/manual_calibration.h"
#include "calib/fit/sensor_fit.h"

namespace calib::server {
namespace {

using ::testing::HasSubstr;
constexpr double kRad = M_PI / 180;

void AddSensor(v1::RobotConfig* config, const std::string& joint, v1::SensorKind kind,
               const std::vector<CalibrationPoint>& table) {
  v1::JointSensor* s = config->add_sensors();
  s->set_joint(joint);
  s->set_kind(kind);
  for (const CalibrationPoint& p : table) {
    v1::CalibrationPoint* row = s->add_manual_calibration();
    row->set_raw(p.raw);
    row->set_angle_deg(p.angle_deg);
  }
}

// A Hall sensor's true curve, S-shaped and off-centre like the simulator's
// (calib/sim/sensors.h): raw 1213 at -20 deg, 2980 at +20 deg.
double HallRaw(double angle_deg) {
  return 2150 + 800 * std::tanh((angle_deg - 4) / 15) + 10 * angle_deg;
}

// The paper's rational model fitted (FitSensor) to that curve: realistic p, q.
v1::RationalCurve FitHallCurve() {
  std::vector<double> raw, angle_rad;
  for (int i = 0; i <= 2000; ++i) {
    const double a = -20 + 40.0 * i / 2000;
    raw.push_back(HallRaw(a));
    angle_rad.push_back(a * kRad);
  }
  absl::StatusOr<fit::SensorFit> f =
      fit::FitSensor(SensorKind::kHall, raw, angle_rad, {-20 * kRad, 20 * kRad}, {}, nullptr);
  EXPECT_TRUE(f.ok()) << f.status();
  v1::RationalCurve c;
  if (!f.ok()) return c;
  c.set_mu(f->rational.mu);
  c.set_sigma(f->rational.sigma);
  for (double p : f->rational.p) c.add_p(p);
  for (double q : f->rational.q) c.add_q(q);
  c.set_raw_min(f->rational.raw_min);
  c.set_raw_max(f->rational.raw_max);
  return c;
}
const v1::RationalCurve& FittedHallCurve() {
  static const v1::RationalCurve* curve = new v1::RationalCurve(FitHallCurve());  // fit once
  return *curve;
}

// An affine pot joint, a rational Hall joint (with a loop-closure-like
// correction), a joint kept manual, and a config sensor the result omits.
struct Fixture {
  v1::Robot robot;
  v1::CalibrationResult result;
  Fixture() {
    robot.set_name("robots/hand-1");
    robot.set_display_name("Hand one");
    robot.set_builtin_model("shadow_hand");
    v1::RobotConfig* config = robot.mutable_config();
    AddSensor(config, "FFJ3", v1::POTENTIOMETER,
              {{3480, 0}, {2792, 22.5}, {2067, 45}, {1380, 67.5}, {660, 90}});
    AddSensor(config, "FFJ4", v1::HALL,
              {{1200, -20}, {1500, -10}, {2100, 0}, {2700, 10}, {3000, 20}});
    AddSensor(config, "LFJ5", v1::POTENTIOMETER, {{1000.5, 0}, {1800, 22.5}, {2500.25, 45}});
    AddSensor(config, "THJ5", v1::HALL, {{3100, -60}, {2050, 0}, {1000, 60}});

    result.set_name("robots/hand-1/calibrations/c1");
    v1::JointResult* pot = result.add_joints();
    pot->set_joint("FFJ3");
    pot->set_kind(v1::POTENTIOMETER);
    pot->set_joint_status(v1::JOINT_OK);
    pot->mutable_affine()->set_slope_rad_per_count(-90.0 / 2820 * kRad);
    pot->mutable_affine()->set_offset_rad(3480 * 90.0 / 2820 * kRad);
    pot->set_correction_gain(1);
    pot->set_residual_rms_deg(0.12);
    pot->set_samples(4000);
    pot->set_raw_min(700);
    pot->set_raw_max(3400);
    pot->add_warnings("low_coverage: 0.31 of the joint range");

    v1::JointResult* hall = result.add_joints();
    hall->set_joint("FFJ4");
    hall->set_kind(v1::HALL);
    hall->set_joint_status(v1::JOINT_OK);
    *hall->mutable_rational() = FittedHallCurve();
    hall->set_correction_offset_rad(0.002);
    hall->set_correction_gain(0.995);
    hall->set_loop_corrected(true);
    hall->set_raw_min(hall->rational().raw_min());
    hall->set_raw_max(hall->rational().raw_max());
    hall->set_zero_sigma_deg(std::numeric_limits<double>::quiet_NaN());  // -> null
    hall->set_zero_gauge_sigma_deg(0.01);
    hall->set_sigma_rms_deg(0.05);
    for (double raw : {hall->raw_min(), hall->raw_max()}) {
      v1::SigmaPoint* b = hall->add_sigma_band();
      b->set_raw(raw);
      b->set_sigma_deg(raw == hall->raw_min() ? 0.04 : 0.06);
    }

    v1::JointResult* manual = result.add_joints();
    manual->set_joint("LFJ5");
    manual->set_kind(v1::POTENTIOMETER);
    manual->set_joint_status(v1::JOINT_UNOBSERVED);
    manual->set_message("no frame gave a valid marker angle");
    manual->set_correction_gain(1);

    for (double v : {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}) result.add_rotation(v);
    for (double v : {0.1, -0.2, 0.3}) result.add_translation_m(v);
    v1::MarkerResult* m = result.add_markers();
    m->set_id("12");
    for (double v : {0.01, 0.02, 0.03}) m->add_measured_m(v);
    for (double v : {0.0101, 0.0199, 0.0302}) m->add_identified_m(v);
    m->set_shift_m(0.00024);
    m->set_visible_samples(28800);
    v1::LoopTestResult* loop = result.add_loop_test();
    loop->set_session("robots/hand-1/sessions/loop-1");
    loop->set_thumb("th");
    loop->set_finger("ff");
    loop->mutable_manual()->set_mean_m(0.0041);
    loop->mutable_calibrated()->set_mean_m(0.0012);
    result.set_residual_rms_m(0.0009);
    result.add_warnings("weak_zero: WRJ2");
  }
  const v1::JointResult& joint(int k) const { return result.joints(k); }
};

using Rows = std::vector<CalibrationPoint>;

std::vector<std::pair<std::string, Rows>> ParseShadow(const std::string& yaml) {
  std::vector<std::pair<std::string, Rows>> out;
  YAML::Node root = YAML::Load(yaml);
  for (const YAML::Node& entry : root["sr_calibrations"]) {
    Rows rows;
    for (const YAML::Node& row : entry[1])
      rows.push_back({row[0].as<double>(), row[1].as<double>()});
    out.emplace_back(entry[0].as<std::string>(), rows);
  }
  return out;
}

Rows ConfigRows(const v1::Robot& robot, int sensor) {
  Rows rows;
  for (const auto& p : robot.config().sensors(sensor).manual_calibration())
    rows.push_back({p.raw(), p.angle_deg()});
  return rows;
}

// Largest |driver(raw) - curve(raw)| on a 0.05-count grid over [lo, hi].
double DriverError(const Rows& rows, const v1::JointResult& j, const v1::RobotConfig& config,
                   double lo, double hi) {
  auto driver = fit::PiecewiseLinearCalibration::Create(rows);
  EXPECT_TRUE(driver.ok()) << j.joint() << ": " << driver.status();
  if (!driver.ok()) return INFINITY;
  double worst = 0;
  for (double raw = lo; raw <= hi; raw += 0.05) {
    worst =
        std::max(worst, std::abs(driver->AngleDegFromRaw(raw) - *JointAngleDeg(j, config, raw)));
  }
  return worst;
}

void ExpectStrictlyMonotonic(const Rows& rows, const std::string& joint) {
  ASSERT_GE(rows.size(), 2u) << joint;
  const double sr = rows[1].raw - rows[0].raw, sa = rows[1].angle_deg - rows[0].angle_deg;
  for (size_t k = 1; k < rows.size(); ++k) {
    EXPECT_GT((rows[k].raw - rows[k - 1].raw) * sr, 0) << joint << " row " << k;
    EXPECT_GT((rows[k].angle_deg - rows[k - 1].angle_deg) * sa, 0) << joint << " row " << k;
  }
}

TEST(JointAngleDeg, EvaluatesCurvesWithCorrectionsAndManualTables) {
  Fixture f;
  const v1::RobotConfig& config = f.robot.config();
  EXPECT_NEAR(*JointAngleDeg(f.joint(0), config, 3480), 0, 1e-9);
  EXPECT_NEAR(*JointAngleDeg(f.joint(0), config, 660), 90, 1e-9);

  const v1::RationalCurve& r = f.joint(1).rational();
  fit::RationalHallModel m{r.mu(),           r.sigma(),   {r.p(0), r.p(1), r.p(2), r.p(3)},
                           {r.q(0), r.q(1)}, r.raw_min(), r.raw_max()};
  for (double raw : {900.0, 1500.0, 2100.0, 2999.0, 3500.0}) {  // incl. the linear extension
    EXPECT_DOUBLE_EQ(*JointAngleDeg(f.joint(1), config, raw),
                     (0.002 + 0.995 * m.AngleRadFromRaw(raw)) / kRad);
  }
  // A realistic fit: a cubic over a quadratic only approximates the tanh truth.
  for (double a = -20; a <= 20; a += 2.5) {
    EXPECT_NEAR((*JointAngleDeg(f.joint(1), config, HallRaw(a)) * kRad - 0.002) / 0.995 / kRad, a,
                0.5);
  }
  // Kept manual: the table, not the (absent) curve.
  EXPECT_DOUBLE_EQ(*JointAngleDeg(f.joint(2), config, 1800), 22.5);
  EXPECT_NEAR(*JointAngleDeg(f.joint(2), config, (1800 + 2500.25) / 2), 33.75, 1e-12);
}

TEST(ExportShadowYaml, TablesStayWithinTheBoundAndAreMinimalAndMonotonic) {
  Fixture f;
  const v1::RobotConfig& config = f.robot.config();
  for (double bound : {0.1, 0.05, 0.01}) {
    absl::StatusOr<ShadowYamlExport> y = ExportShadowYaml(f.result, f.robot, bound);
    ASSERT_TRUE(y.ok()) << y.status();
    auto parsed = ParseShadow(y->yaml);
    ASSERT_EQ(parsed.size(), 4u) << y->yaml;
    ASSERT_EQ(y->joints.size(), 4u);
    int max_points = 0;
    double max_error = 0;
    for (size_t k = 0; k < parsed.size(); ++k) {
      const auto& [name, rows] = parsed[k];
      const ShadowJointTable& t = y->joints[k];
      EXPECT_EQ(name, t.joint);
      ASSERT_EQ(rows.size(), t.points.size()) << name;
      ExpectStrictlyMonotonic(rows, name);
      max_points = std::max<int>(max_points, rows.size());
      max_error = std::max(max_error, t.max_error_deg);
      if (!t.fitted) continue;
      const v1::JointResult& j = f.joint(k);
      EXPECT_LT(rows.front().angle_deg, rows.back().angle_deg) << name;  // increasing angle
      const double err = DriverError(rows, j, config, t.raw_min, t.raw_max);
      EXPECT_LE(err, bound) << name;
      EXPECT_NEAR(err, t.max_error_deg, 1e-5) << name;
      // The table reaches past the rational form's ends, so the driver's
      // extrapolation beyond the table is the curve's own linear extension.
      EXPECT_LE(DriverError(rows, j, config, t.raw_min - 500, t.raw_max + 500), bound) << name;
      EXPECT_LE(t.raw_min, 1200) << name;  // covers the manual table's range
      EXPECT_GE(t.raw_max, name == "FFJ3" ? 3480 : 3000) << name;
      std::printf("[figure] %s (%s): %zu points for %g deg, error left %.6f deg, raw %g..%g\n",
                  name.c_str(), j.has_affine() ? "affine" : "rational", rows.size(), bound,
                  t.max_error_deg, t.raw_min, t.raw_max);
    }
    EXPECT_EQ(y->max_table_points, max_points);
    EXPECT_EQ(y->max_interpolation_error_deg, max_error);
    EXPECT_EQ(y->joints[0].points.size(), 2u);  // affine: a line is two points
    EXPECT_GE(y->joints[1].points.size(), 4u);
    EXPECT_LE(y->joints[1].points.size(), bound >= 0.05 ? 16u : 40u);
    // Kept manual and not in the result: the config's rows, unchanged.
    EXPECT_FALSE(y->joints[2].fitted);
    EXPECT_EQ(parsed[2].first, "LFJ5");
    EXPECT_EQ(parsed[3].first, "THJ5");
    for (int s : {2, 3}) {
      const Rows want = ConfigRows(f.robot, s);
      ASSERT_EQ(parsed[s].second.size(), want.size());
      for (size_t k = 0; k < want.size(); ++k) {
        EXPECT_EQ(parsed[s].second[k].raw, want[k].raw);
        EXPECT_EQ(parsed[s].second[k].angle_deg, want[k].angle_deg);
      }
    }
    std::printf("[figure] bound %g deg: max_table_points %d, max error left %.6f deg\n", bound,
                y->max_table_points, y->max_interpolation_error_deg);
  }
}

TEST(ExportShadowYaml, FileLooksLikeShadowsAndIsDeterministic) {
  Fixture f;
  ExportContext ctx;
  ctx.created_by = "calibd 0.1.0";
  ctx.create_time = "2024-05-01T12:00:00Z";
  absl::StatusOr<ShadowYamlExport> a = ExportShadowYaml(f.result, f.robot, 0.05, ctx);
  Fixture g;  // equal input, built again
  absl::StatusOr<ShadowYamlExport> b = ExportShadowYaml(g.result, g.robot, 0.05, ctx);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->yaml, b->yaml);
  EXPECT_THAT(a->yaml, HasSubstr("sr_calibrations: [\n[\"FFJ3\", [["));
  EXPECT_THAT(a->yaml,
              HasSubstr("[\"LFJ5\", [[1000.5, 0.0], [1800.0, 22.5], [2500.25, 45.0]]],\n"));
  EXPECT_THAT(a->yaml, HasSubstr("# created: by calibd 0.1.0 at 2024-05-01T12:00:00Z\n"));
  const std::string table = a->yaml.substr(a->yaml.find("\nsr_calibrations: ["));
  EXPECT_EQ(table.find_first_of("eE", table.find('[')), std::string::npos)
      << "PyYAML reads 1e-06 as a string";
  std::printf("%s", a->yaml.c_str());
}

TEST(ExportShadowYaml, JointLimitsWidenTheTableRange) {
  Fixture f;
  ExportContext ctx;
  ctx.joint_limits_deg["FFJ3"] = {-15, 90};  // -15 deg lies beyond the table's 3480 (0 deg)
  absl::StatusOr<ShadowYamlExport> y = ExportShadowYaml(f.result, f.robot, 0.05, ctx);
  ASSERT_TRUE(y.ok()) << y.status();
  const ShadowJointTable& t = y->joints[0];
  EXPECT_EQ(t.raw_max, std::ceil(3480 + 15 * 2820 / 90.0));
  EXPECT_EQ(t.raw_min, 660);
  EXPECT_EQ(t.points.size(), 2u);
  EXPECT_LT(t.points.front().angle_deg, -15 + 1e-3);

  ctx.joint_limits_deg["FFJ3"] = {-100, 200};  // beyond the ADC: clamped to 0..4095
  y = ExportShadowYaml(f.result, f.robot, 0.05, ctx);
  ASSERT_TRUE(y.ok()) << y.status();
  EXPECT_EQ(y->joints[0].raw_min, 0);
  EXPECT_EQ(y->joints[0].raw_max, 4095);

  ctx.joint_limits_deg["FFJ3"] = {10, 5};
  EXPECT_EQ(ExportShadowYaml(f.result, f.robot, 0.05, ctx).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ExportJson, ParsesBackWithTheDocumentedKeysAndExactNumbers) {
  Fixture f;
  ExportContext ctx;
  ctx.created_by = "calibd 0.1.0";
  ctx.create_time = "2024-05-01T12:00:00Z";
  absl::StatusOr<std::string> text = ExportJson(f.result, f.robot, ctx);
  ASSERT_TRUE(text.ok()) << text.status();
  Fixture g;
  EXPECT_EQ(*text, *ExportJson(g.result, g.robot, ctx));  // deterministic

  const nlohmann::ordered_json doc = nlohmann::ordered_json::parse(*text);
  auto keys = [](const nlohmann::ordered_json& o) {
    std::vector<std::string> k;
    for (auto it = o.begin(); it != o.end(); ++it) k.push_back(it.key());
    return k;
  };
  EXPECT_EQ(keys(doc),
            (std::vector<std::string>{"schema", "robot", "calibration", "created", "joints",
                                      "transform", "residual_rms_m", "clock_offset_s",
                                      "clock_offset_estimated", "sites", "loop_test", "warnings", "model_fidelity"}));
  EXPECT_EQ(doc["schema"], "calib.calibration/1");
  EXPECT_EQ(doc["robot"]["name"], "robots/hand-1");
  EXPECT_EQ(doc["robot"]["model"], "shadow_hand");
  EXPECT_EQ(doc["calibration"]["name"], "robots/hand-1/calibrations/c1");
  EXPECT_EQ(doc["created"]["by"], "calibd 0.1.0");
  EXPECT_EQ(doc["created"]["time"], "2024-05-01T12:00:00Z");

  const auto& joints = doc["joints"];
  ASSERT_EQ(joints.size(), 3u);
  const std::vector<std::string> joint_keys = {
      "joint",   "kind",         "status",      "message",   "source", "curve",   "correction",
      "quality", "manual_table", "table_range", "monotonic", "table",  "warnings"};
  for (const auto& j : joints) EXPECT_EQ(keys(j), joint_keys);

  const auto& pot = joints[0];
  EXPECT_EQ(pot["kind"], "POTENTIOMETER");
  EXPECT_EQ(pot["source"], "fitted");
  EXPECT_EQ(pot["curve"]["model"], "affine");
  EXPECT_EQ(pot["curve"]["slope_rad_per_count"].get<double>(),
            f.joint(0).affine().slope_rad_per_count());
  EXPECT_EQ(pot["curve"]["offset_rad"].get<double>(), f.joint(0).affine().offset_rad());
  EXPECT_EQ(pot["quality"]["residual_rms_deg"].get<double>(), 0.12);
  EXPECT_EQ(pot["quality"]["samples"].get<int>(), 4000);
  EXPECT_EQ(pot["warnings"][0], "low_coverage: 0.31 of the joint range");
  EXPECT_TRUE(pot["monotonic"].get<bool>());

  const auto& hall = joints[1];
  const v1::RationalCurve& r = f.joint(1).rational();
  EXPECT_EQ(hall["curve"]["model"], "rational");
  EXPECT_EQ(hall["curve"]["mu"].get<double>(), r.mu());
  EXPECT_EQ(hall["curve"]["sigma"].get<double>(), r.sigma());
  for (int k = 0; k < 4; ++k) EXPECT_EQ(hall["curve"]["p"][k].get<double>(), r.p(k));
  for (int k = 0; k < 2; ++k) EXPECT_EQ(hall["curve"]["q"][k].get<double>(), r.q(k));
  EXPECT_EQ(hall["curve"]["raw_min"].get<double>(), r.raw_min());
  EXPECT_EQ(hall["correction"]["offset_rad"].get<double>(), 0.002);
  EXPECT_EQ(hall["correction"]["gain"].get<double>(), 0.995);
  EXPECT_TRUE(hall["quality"]["loop_corrected"].get<bool>());
  EXPECT_TRUE(hall["quality"]["zero_sigma_deg"].is_null());  // NaN figure
  EXPECT_EQ(hall["quality"]["zero_gauge_sigma_deg"].get<double>(), 0.01);
  EXPECT_EQ(hall["quality"]["sigma_rms_deg"].get<double>(), 0.05);
  ASSERT_EQ(hall["quality"]["sigma_band"].size(), 2u);
  EXPECT_EQ(hall["quality"]["sigma_band"][1][0].get<double>(), r.raw_max());
  EXPECT_EQ(hall["quality"]["sigma_band"][1][1].get<double>(), 0.06);
  EXPECT_TRUE(joints[2]["quality"]["sigma_band"].empty());  // kept manual: no band
  ASSERT_EQ(hall["table"].size(), 33u);
  for (const auto& row : hall["table"]) {
    EXPECT_EQ(row[1].get<double>(),
              *JointAngleDeg(f.joint(1), f.robot.config(), row[0].get<double>()));
  }
  EXPECT_EQ(hall["table"][0][0].get<double>(), hall["table_range"]["raw_min"].get<double>());

  const auto& manual = joints[2];
  EXPECT_EQ(manual["source"], "manual");
  EXPECT_EQ(manual["status"], "unobserved");
  EXPECT_TRUE(manual["curve"].is_null());
  EXPECT_TRUE(manual["correction"].is_null());
  EXPECT_EQ(manual["manual_table"][2][0].get<double>(), 2500.25);
  EXPECT_EQ(manual["table_range"]["raw_max"].get<double>(), 2501);

  EXPECT_EQ(doc["transform"]["rotation"].size(), 9u);
  EXPECT_EQ(doc["transform"]["translation_m"][1].get<double>(), -0.2);
  EXPECT_EQ(doc["sites"][0]["id"], "12");
  EXPECT_EQ(doc["sites"][0]["identified_m"][2].get<double>(), 0.0302);
  EXPECT_EQ(doc["sites"][0]["visible_samples"].get<int64_t>(), 28800);
  EXPECT_EQ(doc["loop_test"][0]["calibrated"]["mean_m"].get<double>(), 0.0012);
  EXPECT_EQ(doc["residual_rms_m"].get<double>(), 0.0009);
  EXPECT_EQ(doc["warnings"][0], "weak_zero: WRJ2");
}

TEST(ExportPaperForm, CarriesTheParametersExactly) {
  Fixture f;
  absl::StatusOr<std::string> text = ExportPaperForm(f.result, f.robot);
  ASSERT_TRUE(text.ok()) << text.status();
  Fixture g;
  EXPECT_EQ(*text, *ExportPaperForm(g.result, g.robot));
  std::printf("%s", text->c_str());
  YAML::Node doc = YAML::Load(*text);
  EXPECT_EQ(doc["schema"].as<std::string>(), "calib.paper/1");
  EXPECT_EQ(doc["robot"].as<std::string>(), "robots/hand-1");
  ASSERT_EQ(doc["joints"].size(), 3u);
  const YAML::Node pot = doc["joints"][0];
  EXPECT_EQ(pot["model"].as<std::string>(), "affine");
  EXPECT_EQ(pot["slope_rad_per_count"].as<double>(), f.joint(0).affine().slope_rad_per_count());
  EXPECT_EQ(pot["offset_rad"].as<double>(), f.joint(0).affine().offset_rad());
  const YAML::Node hall = doc["joints"][1];
  const v1::RationalCurve& r = f.joint(1).rational();
  EXPECT_EQ(hall["mu"].as<double>(), r.mu());
  EXPECT_EQ(hall["sigma"].as<double>(), r.sigma());
  const char* p_keys[] = {"p1", "p2", "p3", "p4"};
  for (int k = 0; k < 4; ++k) EXPECT_EQ(hall[p_keys[k]].as<double>(), r.p(k));
  EXPECT_EQ(hall["q1"].as<double>(), r.q(0));
  EXPECT_EQ(hall["q2"].as<double>(), r.q(1));
  EXPECT_EQ(hall["raw_max"].as<double>(), r.raw_max());
  EXPECT_EQ(hall["correction_offset_rad"].as<double>(), 0.002);
  EXPECT_EQ(hall["correction_gain"].as<double>(), 0.995);
  const YAML::Node manual = doc["joints"][2];
  EXPECT_EQ(manual["model"].as<std::string>(), "manual");
  EXPECT_EQ(manual["manual_table"][0][0].as<double>(), 1000.5);
}

// Every export (and JointAngleDeg) rejects the same bad joints, naming them.
void ExpectAllReject(const Fixture& f, absl::StatusCode code, const std::string& text) {
  SCOPED_TRACE(text);
  const absl::Status statuses[] = {ExportJson(f.result, f.robot).status(),
                                   ExportShadowYaml(f.result, f.robot).status(),
                                   ExportPaperForm(f.result, f.robot).status()};
  for (const absl::Status& s : statuses) {
    EXPECT_EQ(s.code(), code) << s;
    EXPECT_THAT(s.message(), HasSubstr(text));
  }
}

TEST(ExportErrors, NameTheJointAndTheProblem) {
  {
    Fixture f;
    f.result.mutable_joints(1)->set_joint("FFJ9");
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "joints[1] (joint \"FFJ9\"): not in the robot config");
  }
  {
    Fixture f;
    f.result.mutable_joints(0)->clear_affine();
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "joints[0] (joint \"FFJ3\"): status is \"ok\" but no curve");
  }
  {
    Fixture f;
    f.result.mutable_joints(1)->mutable_rational()->set_p(2, NAN);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "joints[1] (joint \"FFJ4\"): parameter p3 is nan");
  }
  {
    Fixture f;
    f.result.mutable_joints(0)->set_correction_gain(INFINITY);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "(joint \"FFJ3\"): parameter correction_gain is inf");
  }
  {
    Fixture f;
    f.result.mutable_joints(0)->set_correction_gain(0);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument, "correction_gain is 0");
  }
  {
    Fixture f;
    f.result.mutable_joints(1)->mutable_rational()->add_q(1);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "(joint \"FFJ4\"): rational curve has 4 p and 3 q");
  }
  {
    Fixture f;  // x^2 - 1 has roots at x = +-1: a pole inside the range
    auto* r = f.result.mutable_joints(1)->mutable_rational();
    r->set_q(0, 0);
    r->set_q(1, -1);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "(joint \"FFJ4\"): rational curve's denominator");
  }
  {
    Fixture f;
    *f.result.add_joints() = f.result.joints(0);
    ExpectAllReject(f, absl::StatusCode::kInvalidArgument,
                    "joints[3] (joint \"FFJ3\"): appears twice");
  }
  {
    Fixture f;  // the real-world defect of docs/formats.md §2, on the joint kept manual
    auto* rows = f.robot.mutable_config()->mutable_sensors(2)->mutable_manual_calibration();
    rows->Mutable(1)->set_raw(3000);
    ExpectAllReject(
        f, absl::StatusCode::kInvalidArgument,
        "(joint \"LFJ5\"): kept manual (status \"unobserved\") but its manual table is invalid");
  }
}

TEST(ExportErrors, NonMonotonicCurveIsAFailedPreconditionForShadowOnly) {
  Fixture f;
  // x^2 / (x^2 + 1): falls then rises around raw = mu.
  v1::RationalCurve* r = f.result.mutable_joints(1)->mutable_rational();
  for (int k = 0; k < 4; ++k) r->set_p(k, k == 1 ? 1.0 : 0.0);
  r->set_q(0, 0);
  r->set_q(1, 1);
  absl::Status s = ExportShadowYaml(f.result, f.robot).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_THAT(s.message(),
              HasSubstr("joints[1] (joint \"FFJ4\"): the fitted curve is not strictly monotonic"));
  // JSON still describes it, and says so.
  absl::StatusOr<std::string> json = ExportJson(f.result, f.robot);
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_FALSE(nlohmann::json::parse(*json)["joints"][1]["monotonic"].get<bool>());
  EXPECT_TRUE(ExportPaperForm(f.result, f.robot).ok());
}

TEST(ExportErrors, BadArguments) {
  Fixture f;
  for (double bound : {0.0, -1.0, 1e-6, 11.0, static_cast<double>(NAN)}) {
    EXPECT_EQ(ExportShadowYaml(f.result, f.robot, bound).status().code(),
              absl::StatusCode::kInvalidArgument)
        << bound;
  }
  absl::StatusOr<double> a = JointAngleDeg(f.joint(0), f.robot.config(), NAN);
  EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(a.status().message(), HasSubstr("joint \"FFJ3\": raw is nan"));
  v1::JointResult ghost = f.joint(0);
  ghost.set_joint("XXJ1");
  EXPECT_THAT(JointAngleDeg(ghost, f.robot.config(), 2000).status().message(),
              HasSubstr("joint \"XXJ1\": not in the robot config"));
}

}  // namespace
}  // namespace calib::server
