#include "server/calibration_export.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/fit/curve_proto.h"
#include "calib/fit/manual_calibration.h"
#include "calib/pipeline/stage_proto.h"
#include "server/calibration_export_internal.h"

namespace calib::server {
namespace {

using ::calib::v1::CalibrationResult;
using ::calib::v1::JointResult;
using ::calib::v1::JointSensor;
using ::calib::v1::RobotConfig;
// ordered_json keeps insertion order, which is the documented key order.
using Json = nlohmann::ordered_json;

// Spacing of the grid on which monotonicity and interpolation error are
// checked, counts: ADC readings are whole counts, so a quarter count also
// sees the curve between readings.
constexpr double kGridStep = 0.25;
// Written table angles are rounded to this (far below any useful bound).
constexpr double kAngleQuantumDeg = 1e-6;
constexpr double kAdcMin = 0;
constexpr double kAdcMax = 4095;  // 12-bit ADC
constexpr int kJsonTablePoints = 33;
constexpr double kMinErrorBoundDeg = 1e-4;
constexpr double kMaxErrorBoundDeg = 10;

struct Range {
  double lo = 0;
  double hi = 0;
};

std::string Label(int index, const std::string& joint) {
  if (index < 0) return absl::StrFormat("joint \"%s\"", joint);
  return absl::StrFormat("joints[%d] (joint \"%s\")", index, joint);
}

std::string KindName(v1::SensorKind kind) {
  const std::string& name = v1::SensorKind_Name(kind);
  return name.empty() ? absl::StrCat(static_cast<int>(kind)) : name;
}

std::vector<CalibrationPoint> TableFromProto(const JointSensor& sensor) {
  std::vector<CalibrationPoint> out;
  out.reserve(sensor.manual_calibration_size());
  for (const v1::CalibrationPoint& p : sensor.manual_calibration()) {
    out.push_back({p.raw(), p.angle_deg()});
  }
  return out;
}

const JointSensor* FindSensor(const RobotConfig& config, const std::string& joint) {
  for (const JointSensor& s : config.sensors()) {
    if (s.joint() == joint) return &s;
  }
  return nullptr;
}

// One joint's calibration, validated once and then evaluated many times.
class JointCurve {
 public:
  static absl::StatusOr<JointCurve> Make(const JointResult& j, const RobotConfig& config,
                                         const std::string& label);

  bool fitted() const { return fitted_.has_value(); }
  const char* form_name() const {
    if (!fitted_) return "manual";
    return fitted_->fit.kind == SensorKind::kHall ? "rational" : "affine";
  }
  const JointSensor& sensor() const { return *sensor_; }
  // Where the rational form (not its linear extension) is used.
  std::optional<Range> rational_range() const {
    if (!fitted_ || fitted_->fit.kind != SensorKind::kHall) return std::nullopt;
    return Range{fitted_->fit.rational.raw_min, fitted_->fit.rational.raw_max};
  }
  // The raw range a table must cover before joint limits widen it; beyond it
  // the calibration is linear (see TableRange).
  const std::optional<Range>& base_range() const { return base_; }

  double Deg(double raw) const {
    return fitted_ ? fitted_->AngleDegFromRaw(raw) : manual_->AngleDegFromRaw(raw);
  }

 private:
  void Cover(double lo, double hi) {
    if (!std::isfinite(lo) || !std::isfinite(hi) || !(hi > lo)) return;
    if (!base_) {
      base_ = Range{lo, hi};
    } else {
      base_->lo = std::min(base_->lo, lo);
      base_->hi = std::max(base_->hi, hi);
    }
  }

  const JointSensor* sensor_ = nullptr;
  std::optional<fit::FittedCurve> fitted_;
  std::optional<fit::PiecewiseLinearCalibration> manual_;
  std::optional<Range> base_;
};

absl::StatusOr<JointCurve> JointCurve::Make(const JointResult& j, const RobotConfig& config,
                                            const std::string& label) {
  JointCurve c;
  c.sensor_ = FindSensor(config, j.joint());
  if (c.sensor_ == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(label, ": not in the robot config (no sensor on that joint)"));
  }
  absl::StatusOr<fit::PiecewiseLinearCalibration> manual =
      fit::PiecewiseLinearCalibration::Create(TableFromProto(*c.sensor_));
  if (j.joint_status() != v1::JOINT_OK) {
    if (!manual.ok()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: kept manual (status \"%s\") but its manual table is invalid: %s", label,
          pipeline::JointStatusProtoName(j.joint_status()), manual.status().message()));
    }
    c.manual_.emplace(*std::move(manual));
    c.Cover(c.manual_->raw_min(), c.manual_->raw_max());
    return c;
  }
  absl::StatusOr<fit::FittedCurve> fitted = fit::FittedCurveFromProto(j, label);
  if (!fitted.ok()) return fitted.status();
  c.fitted_ = *std::move(fitted);
  // A count of the linear extension on each side of a rational form: a table
  // then always has rows beyond it (see BuildTable).
  if (std::optional<Range> rr = c.rational_range()) c.Cover(rr->lo - 1, rr->hi + 1);
  c.Cover(j.raw_min(), j.raw_max());
  if (manual.ok()) c.Cover(manual->raw_min(), manual->raw_max());
  return c;
}

struct PreparedJoint {
  const JointResult* result = nullptr;
  std::string label;
  JointCurve curve;
};

absl::StatusOr<std::vector<PreparedJoint>> Prepare(const CalibrationResult& result,
                                                   const RobotConfig& config) {
  std::vector<PreparedJoint> out;
  absl::flat_hash_set<std::string> seen;
  for (int i = 0; i < result.joints_size(); ++i) {
    const JointResult& j = result.joints(i);
    std::string label = Label(i, j.joint());
    if (!seen.insert(j.joint()).second) {
      return absl::InvalidArgumentError(absl::StrCat(label, ": appears twice in the result"));
    }
    absl::StatusOr<JointCurve> curve = JointCurve::Make(j, config, label);
    if (!curve.ok()) return curve.status();
    out.push_back({&j, std::move(label), *std::move(curve)});
  }
  return out;
}

// The raw range a joint's tables cover (ExportShadowYaml's header comment).
absl::StatusOr<Range> TableRange(const JointCurve& c, const std::string& joint,
                                 const std::string& label, const ExportContext& context) {
  if (!c.base_range()) {
    return absl::InvalidArgumentError(absl::StrCat(
        label, ": no raw range to tabulate (no fitted raw range and no valid manual table)"));
  }
  Range r = *c.base_range();
  if (auto it = context.joint_limits_deg.find(joint); it != context.joint_limits_deg.end()) {
    const JointLimitsDeg& lim = it->second;
    if (!std::isfinite(lim.lower) || !std::isfinite(lim.upper) || !(lim.lower < lim.upper)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: joint limits %g..%g deg must be finite with lower < upper", label,
                          lim.lower, lim.upper));
    }
    // The base range contains the fitted range and the manual table, and
    // beyond both the calibration is linear, so a limit's raw outside the
    // base range is one division away.
    const Range base = r;
    const double f_lo = c.Deg(base.lo), f_hi = c.Deg(base.hi);
    const double s_lo = f_lo - c.Deg(base.lo - 1), s_hi = c.Deg(base.hi + 1) - f_hi;
    for (double limit : {lim.lower, lim.upper}) {
      if (s_hi != 0) {
        const double raw = base.hi + (limit - f_hi) / s_hi;
        if (raw > base.hi) r.hi = std::max(r.hi, std::min(raw, kAdcMax));
      }
      if (s_lo != 0) {
        const double raw = base.lo + (limit - f_lo) / s_lo;
        if (raw < base.lo) r.lo = std::min(r.lo, std::max(raw, kAdcMin));
      }
    }
  }
  // Whole counts: table rows sit on whole counts, like ADC readings.
  return Range{std::floor(r.lo), std::ceil(r.hi)};
}

// The check grid over r: r.lo, r.lo + kGridStep, ..., r.hi.
std::vector<double> Grid(Range r) {
  const int n = std::max(1, static_cast<int>(std::ceil((r.hi - r.lo) / kGridStep)));
  std::vector<double> raws(n + 1);
  for (int i = 0; i <= n; ++i) raws[i] = i == n ? r.hi : r.lo + i * kGridStep;
  return raws;
}

// Empty when the curve is strictly monotonic on Grid(r); else where it is not.
std::optional<std::string> NotMonotonic(const JointCurve& c, Range r) {
  const std::vector<double> raws = Grid(r);
  double prev = c.Deg(raws[0]), sign = 0;
  for (size_t i = 1; i < raws.size(); ++i) {
    const double v = c.Deg(raws[i]), d = v - prev;
    if (!std::isfinite(v) || d == 0 || (sign != 0 && (d > 0) != (sign > 0))) {
      return absl::StrFormat("angle goes %.6f -> %.6f deg as raw goes %g -> %g", prev, v,
                             raws[i - 1], raws[i]);
    }
    sign = d;
    prev = v;
  }
  return std::nullopt;
}

// Largest |chord - curve| strictly inside (a, b), on the grid from a.
double ChordError(const JointCurve& c, double a, double fa, double b, double fb) {
  const int n = static_cast<int>(std::ceil((b - a) / kGridStep));
  double worst = 0;
  for (int i = 1; i < n; ++i) {
    const double raw = a + i * kGridStep;
    worst = std::max(worst, std::abs(fa + (raw - a) * (fb - fa) / (b - a) - c.Deg(raw)));
  }
  return worst;
}

double RoundAngle(double deg) {
  // Dividing by the exact 1e6 (not multiplying by the inexact 1e-6) gives the
  // double nearest the decimal, which then prints with at most 6 decimals.
  return std::round(deg * 1e6) / 1e6 + 0.0;  // + 0.0: no "-0"
}

// A fitted joint's Shadow table over r (ExportShadowYaml's header comment).
absl::StatusOr<ShadowJointTable> BuildTable(const PreparedJoint& pj, Range r, double bound_deg) {
  const JointCurve& c = pj.curve;
  if (std::optional<std::string> bad = NotMonotonic(c, r)) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: the fitted curve is not strictly monotonic over the table range raw %g..%g (%s); "
        "Shadow's driver rejects non-monotonic tables",
        pj.label, r.lo, r.hi, *bad));
  }
  // Rows at the whole counts just past the rational form's ends make the
  // table exact beyond them, where the curve is linear, and so make the
  // driver's extrapolation past the table exact too.
  std::vector<double> stops;
  if (std::optional<Range> rr = c.rational_range()) {
    for (double x : {std::floor(rr->lo), std::ceil(rr->hi)}) {
      if (x > r.lo && x < r.hi) stops.push_back(x);
    }
  }
  stops.push_back(r.hi);
  std::sort(stops.begin(), stops.end());
  // Leaves room for the rounding of the written angles.
  const double tol = bound_deg - kAngleQuantumDeg;
  auto fits = [&](double a, double b) { return ChordError(c, a, c.Deg(a), b, c.Deg(b)) <= tol; };
  std::vector<double> knots = {r.lo};
  for (double stop : stops) {
    double cur = knots.back();
    while (cur < stop) {
      if (fits(cur, stop)) {
        knots.push_back(stop);
        break;
      }
      // Greedy: the farthest whole count the chord from `cur` may reach.
      // Binary search assumes the chord error grows with the segment, which
      // holds between inflection points; elsewhere it still only ever picks
      // an end that fits (or the nearest count, when nothing shorter exists).
      double lo = std::floor(cur) + 1, hi = std::ceil(stop) - 1;
      if (lo > hi) {  // no whole count to split at
        knots.push_back(stop);
        break;
      }
      if (fits(cur, lo)) {
        while (lo < hi) {
          const double mid = std::floor((lo + hi + 1) / 2);
          if (fits(cur, mid))
            lo = mid;
          else
            hi = mid - 1;
        }
      }
      knots.push_back(lo);
      cur = lo;
    }
  }
  ShadowJointTable t{
      .joint = pj.result->joint(), .fitted = true, .points = {}, .raw_min = r.lo, .raw_max = r.hi};
  for (double raw : knots) t.points.push_back({raw, RoundAngle(c.Deg(raw))});
  absl::StatusOr<fit::PiecewiseLinearCalibration> driver =
      fit::PiecewiseLinearCalibration::Create(t.points);
  if (!driver.ok()) {
    return absl::FailedPreconditionError(absl::StrCat(
        pj.label, ": table not valid for the driver after rounding angles to 1e-6 deg: ",
        driver.status().message()));
  }
  // Re-measured on the rows as written, the way the driver will use them.
  for (double raw : Grid(r)) {
    t.max_error_deg =
        std::max(t.max_error_deg, std::abs(driver->AngleDegFromRaw(raw) - c.Deg(raw)));
  }
  if (t.max_error_deg > bound_deg) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "%s: rows on whole counts cannot keep the interpolation error within %g deg (%g left)",
        pj.label, bound_deg, t.max_error_deg));
  }
  if (t.points.back().angle_deg < t.points.front().angle_deg) {
    std::reverse(t.points.begin(), t.points.end());  // increasing angle, like jig tables
  }
  return t;
}

// A YAML plain scalar that reads back as exactly `v`: fixed notation with the
// fewest decimals that round-trip (PyYAML, which ROS uses, reads "1e-06" as
// a string, so never exponents unless unavoidable, and then with a '.').
std::string YamlNumber(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  v += 0.0;  // no "-0.0"
  for (int digits = 1; digits <= 40; ++digits) {
    std::string s = absl::StrFormat("%.*f", digits, v);
    if (std::strtod(s.c_str(), nullptr) == v) return s;
  }
  return absl::StrFormat("%.17e", v);
}

// JSON string syntax is valid YAML double-quoted syntax.
std::string Quoted(const std::string& s) {
  return Json(s).dump(-1, ' ', false, Json::error_handler_t::replace);
}

// Comments end at a line break; user text must not start a YAML line.
std::string CommentText(std::string s) {
  for (char& ch : s) {
    if (static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f) ch = ' ';
  }
  return s;
}

std::string YamlRows(const std::vector<CalibrationPoint>& rows) {
  std::string out = "[";
  for (size_t k = 0; k < rows.size(); ++k) {
    absl::StrAppend(&out, k ? ", " : "", "[", YamlNumber(rows[k].raw), ", ",
                    YamlNumber(rows[k].angle_deg), "]");
  }
  return out + "]";
}

Json RowsJson(const std::vector<CalibrationPoint>& rows) {
  Json out = Json::array();
  for (const CalibrationPoint& p : rows) out.push_back(Json::array({p.raw, p.angle_deg}));
  return out;
}

// [[raw, sigma_deg], ...], as the tables.
Json SigmaBandJson(const google::protobuf::RepeatedPtrField<v1::SigmaPoint>& band) {
  Json out = Json::array();
  for (const v1::SigmaPoint& p : band) out.push_back(Json::array({p.raw(), p.sigma_deg()}));
  return out;
}

using internal::ArrayJson;

Json LoopStatsJson(const v1::LoopTestStats& s) {
  return Json{{"frames", s.frames()},
              {"mean_m", s.mean_m()},
              {"median_m", s.median_m()},
              {"p95_m", s.p95_m()},
              {"max_m", s.max_m()}};
}

absl::StatusOr<Json> JointJson(const PreparedJoint& pj, const ExportContext& context) {
  const JointResult& j = *pj.result;
  const JointCurve& c = pj.curve;
  Json curve = nullptr, correction = nullptr;
  if (c.fitted()) {
    if (j.has_affine()) {
      curve = Json{{"model", "affine"},
                   {"slope_rad_per_count", j.affine().slope_rad_per_count()},
                   {"offset_rad", j.affine().offset_rad()}};
    } else {
      const v1::RationalCurve& r = j.rational();
      curve = Json{{"model", "rational"},   {"mu", r.mu()},          {"sigma", r.sigma()},
                   {"p", ArrayJson(r.p())}, {"q", ArrayJson(r.q())}, {"raw_min", r.raw_min()},
                   {"raw_max", r.raw_max()}};
    }
    correction = Json{{"offset_rad", j.correction_offset_rad()}, {"gain", j.correction_gain()}};
  }
  absl::StatusOr<Range> range = TableRange(c, j.joint(), pj.label, context);
  if (!range.ok()) return range.status();
  std::vector<CalibrationPoint> samples;
  for (int i = 0; i < kJsonTablePoints; ++i) {
    const double raw = range->lo + (range->hi - range->lo) * i / (kJsonTablePoints - 1);
    samples.push_back({raw, c.Deg(raw)});
  }
  return Json{{"joint", j.joint()},
              {"kind", KindName(j.kind())},
              {"status", std::string(pipeline::JointStatusProtoName(j.joint_status()))},
              {"message", j.message()},
              {"source", c.fitted() ? "fitted" : "manual"},
              {"curve", curve},
              {"correction", correction},
              {"quality", Json{{"residual_rms_deg", j.residual_rms_deg()},
                               {"samples", j.samples()},
                               {"covered_range_fraction", j.covered_range_fraction()},
                               {"raw_min", j.raw_min()},
                               {"raw_max", j.raw_max()},
                               {"zero_sigma_deg", j.zero_sigma_deg()},
                               {"zero_gauge_sigma_deg", j.zero_gauge_sigma_deg()},
                               {"sigma_rms_deg", j.sigma_rms_deg()},
                               {"sigma_band", SigmaBandJson(j.sigma_band())},
                               {"raw_outside_table_fraction", j.raw_outside_table_fraction()},
                               {"max_change_vs_manual_deg", j.max_change_vs_manual_deg()},
                               {"loop_corrected", j.loop_corrected()}}},
              {"manual_table", RowsJson(TableFromProto(c.sensor()))},
              {"table_range", Json{{"raw_min", range->lo}, {"raw_max", range->hi}}},
              {"monotonic", !NotMonotonic(c, *range).has_value()},
              {"table", RowsJson(samples)},
              {"warnings", ArrayJson(j.warnings())}};
}

std::string ModelName(const v1::Robot& robot) {
  return robot.model_case() == v1::Robot::kMjcf ? "mjcf" : robot.builtin_model();
}

}  // namespace

absl::StatusOr<double> JointAngleDeg(const calib::v1::JointResult& joint,
                                     const calib::v1::RobotConfig& config, double raw) {
  const std::string label = Label(-1, joint.joint());
  absl::StatusOr<JointCurve> curve = JointCurve::Make(joint, config, label);
  if (!curve.ok()) return curve.status();
  if (!std::isfinite(raw)) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: raw is %g", label, raw));
  }
  return curve->Deg(raw);
}

absl::StatusOr<std::string> ExportJson(const calib::v1::CalibrationResult& result,
                                       const calib::v1::Robot& robot,
                                       const ExportContext& context) {
  absl::StatusOr<std::vector<PreparedJoint>> joints = Prepare(result, robot.config());
  if (!joints.ok()) return joints.status();
  Json joints_json = Json::array();
  for (const PreparedJoint& pj : *joints) {
    absl::StatusOr<Json> j = JointJson(pj, context);
    if (!j.ok()) return j.status();
    joints_json.push_back(*std::move(j));
  }
  Json sites = Json::array();
  for (const v1::MarkerResult& m : result.markers()) {
    sites.push_back(Json{{"id", m.id()},
                         {"measured_m", ArrayJson(m.measured_m())},
                         {"identified_m", ArrayJson(m.identified_m())},
                         {"shift_m", m.shift_m()},
                         {"visible_samples", m.visible_samples()},
                         {"outlier_samples", m.outlier_samples()},
                         {"residual_rms_m", m.residual_rms_m()}});
  }
  Json loops = Json::array();
  for (const v1::LoopTestResult& l : result.loop_test()) {
    loops.push_back(Json{{"session", l.session()},
                         {"thumb", l.thumb()},
                         {"finger", l.finger()},
                         {"manual", LoopStatsJson(l.manual())},
                         {"calibrated", LoopStatsJson(l.calibrated())}});
  }
  const Json doc{{"schema", kCalibrationJsonSchema},
                 {"robot", Json{{"name", robot.name()},
                                {"display_name", robot.display_name()},
                                {"model", ModelName(robot)}}},
                 {"calibration", Json{{"name", result.name()}}},
                 {"created", Json{{"by", context.created_by}, {"time", context.create_time}}},
                 {"joints", joints_json},
                 {"transform", Json{{"rotation", ArrayJson(result.rotation())},
                                    {"translation_m", ArrayJson(result.translation_m())}}},
                 {"residual_rms_m", result.residual_rms_m()},
                 {"clock_offset_s", result.clock_offset_s()},
                 {"clock_offset_estimated", result.clock_offset_estimated()},
                 {"sites", sites},
                 {"loop_test", loops},
                 {"warnings", ArrayJson(result.warnings())},
                 {"model_fidelity", internal::ModelFidelityJson(result.model())}};
  return doc.dump(2, ' ', false, Json::error_handler_t::replace) + "\n";
}

absl::StatusOr<ShadowYamlExport> ExportShadowYaml(const calib::v1::CalibrationResult& result,
                                                  const calib::v1::Robot& robot,
                                                  double max_error_deg,
                                                  const ExportContext& context) {
  if (!std::isfinite(max_error_deg) || max_error_deg < kMinErrorBoundDeg ||
      max_error_deg > kMaxErrorBoundDeg) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_error_deg is %g; it must be in [%g, %g] deg", max_error_deg,
                        kMinErrorBoundDeg, kMaxErrorBoundDeg));
  }
  const RobotConfig& config = robot.config();
  absl::StatusOr<std::vector<PreparedJoint>> joints = Prepare(result, config);
  if (!joints.ok()) return joints.status();

  ShadowYamlExport out;
  std::vector<std::string> notes;  // one comment line per joint
  for (const PreparedJoint& pj : *joints) {
    const JointResult& j = *pj.result;
    if (!pj.curve.fitted()) {
      out.joints.push_back({.joint = j.joint(), .points = TableFromProto(pj.curve.sensor())});
      notes.push_back(absl::StrFormat(
          "manual (status \"%s\"), %d points",
          CommentText(std::string(pipeline::JointStatusProtoName(j.joint_status()))),
          out.joints.back().points.size()));
      continue;
    }
    absl::StatusOr<Range> range = TableRange(pj.curve, j.joint(), pj.label, context);
    if (!range.ok()) return range.status();
    absl::StatusOr<ShadowJointTable> table = BuildTable(pj, *range, max_error_deg);
    if (!table.ok()) return table.status();
    notes.push_back(absl::StrFormat("fitted %s, %d points over raw %g..%g, max error %.6f deg",
                                    pj.curve.form_name(), table->points.size(), range->lo,
                                    range->hi, table->max_error_deg));
    out.joints.push_back(*std::move(table));
  }
  // Sensors the result does not mention keep their manual table, so the file
  // is complete for the driver.
  for (int i = 0; i < config.sensors_size(); ++i) {
    const JointSensor& s = config.sensors(i);
    if (std::any_of(joints->begin(), joints->end(),
                    [&](const PreparedJoint& pj) { return pj.result->joint() == s.joint(); })) {
      continue;
    }
    std::vector<CalibrationPoint> rows = TableFromProto(s);
    if (absl::Status v = fit::PiecewiseLinearCalibration::Validate(rows); !v.ok()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("config.sensors[%d] (joint \"%s\"): not in the result; manual table: %s",
                          i, s.joint(), v.message()));
    }
    notes.push_back(absl::StrFormat("manual (not in the result), %d points", rows.size()));
    out.joints.push_back({.joint = s.joint(), .points = std::move(rows)});
  }
  for (const ShadowJointTable& t : out.joints) {
    out.max_table_points = std::max(out.max_table_points, static_cast<int>(t.points.size()));
    out.max_interpolation_error_deg = std::max(out.max_interpolation_error_deg, t.max_error_deg);
  }
  std::string& y = out.yaml;
  absl::StrAppend(
      &y, "# Shadow Hand joint calibration (sr_calibrations), written by calib (docs/export.md).\n",
      "# robot: ", CommentText(robot.name()), " (", CommentText(robot.display_name()), ")\n",
      "# calibration: ", CommentText(result.name()), "\n# created: by ",
      CommentText(context.created_by), " at ", CommentText(context.create_time), "\n");
  absl::StrAppend(
      &y, absl::StrFormat("# Fitted joints: interpolation within %g deg of the fitted "
                          "curve over each table's raw range.\n# Largest table %d "
                          "points, largest error left %.6f deg.\n",
                          max_error_deg, out.max_table_points, out.max_interpolation_error_deg));
  for (size_t k = 0; k < out.joints.size(); ++k) {
    absl::StrAppend(&y, "#   ", CommentText(out.joints[k].joint), ": ", notes[k], "\n");
  }
  absl::StrAppend(&y, "sr_calibrations: [\n");
  for (const ShadowJointTable& t : out.joints) {
    absl::StrAppend(&y, "[", Quoted(t.joint), ", ", YamlRows(t.points), "],\n");
  }
  absl::StrAppend(&y, "]\n");
  return out;
}

absl::StatusOr<std::string> ExportPaperForm(const calib::v1::CalibrationResult& result,
                                            const calib::v1::Robot& robot,
                                            const ExportContext& context) {
  absl::StatusOr<std::vector<PreparedJoint>> joints = Prepare(result, robot.config());
  if (!joints.ok()) return joints.status();
  std::string y =
      "# Joint-sensor calibration in the paper's parameter form (Chadalavada & Kumar, III-D/E):\n"
      "# angle_rad = correction_offset_rad + correction_gain * curve(raw) (docs/export.md).\n";
  for (const auto& [key, value] : {std::pair<const char*, std::string>{"schema", kPaperFormSchema},
                                   {"robot", robot.name()},
                                   {"calibration", result.name()},
                                   {"created_by", context.created_by},
                                   {"create_time", context.create_time}}) {
    absl::StrAppend(&y, key, ": ", Quoted(value), "\n");
  }
  absl::StrAppend(&y, joints->empty() ? "joints: []\n" : "joints:\n");
  for (const PreparedJoint& pj : *joints) {
    const JointResult& j = *pj.result;
    absl::StrAppend(
        &y, "  - joint: ", Quoted(j.joint()), "\n    kind: ", Quoted(KindName(j.kind())),
        "\n    status: ", Quoted(std::string(pipeline::JointStatusProtoName(j.joint_status()))),
        "\n    model: ", Quoted(pj.curve.form_name()), "\n");
    if (!pj.curve.fitted()) {
      absl::StrAppend(&y, "    manual_table: ", YamlRows(TableFromProto(pj.curve.sensor())), "\n");
      continue;
    }
    for (const auto& [key, v] : fit::PaperParams(j)) {
      absl::StrAppend(&y, "    ", key, ": ", YamlNumber(v), "\n");
    }
  }
  return y;
}

}  // namespace calib::server
