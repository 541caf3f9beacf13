#include "calib/fit/curve_proto.h"

#include <cmath>

#include "absl/strings/str_format.h"
#include "calib/pipeline/stage_proto.h"

namespace calib::fit {

double FittedCurve::AngleRadFromRaw(double raw) const {
  return correction_offset_rad + correction_gain * fit.AngleRadFromRaw(raw);
}

double FittedCurve::AngleDegFromRaw(double raw) const {
  return AngleRadFromRaw(raw) * (180.0 / M_PI);
}

std::vector<std::pair<std::string, double>> PaperParams(const v1::JointResult& j) {
  std::vector<std::pair<std::string, double>> out;
  if (j.has_affine()) {
    out = {{"slope_rad_per_count", j.affine().slope_rad_per_count()},
           {"offset_rad", j.affine().offset_rad()}};
  } else {
    const v1::RationalCurve& r = j.rational();
    out = {{"mu", r.mu()},           {"sigma", r.sigma()},    {"p1", r.p(0)}, {"p2", r.p(1)},
           {"p3", r.p(2)},           {"p4", r.p(3)},          {"q1", r.q(0)}, {"q2", r.q(1)},
           {"raw_min", r.raw_min()}, {"raw_max", r.raw_max()}};
  }
  out.push_back({"correction_offset_rad", j.correction_offset_rad()});
  out.push_back({"correction_gain", j.correction_gain()});
  return out;
}

absl::StatusOr<FittedCurve> FittedCurveFromProto(const v1::JointResult& j,
                                                 absl::string_view label) {
  if (j.joint_status() != v1::JOINT_OK) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: status \"%s\": it kept its manual calibration", label,
                        pipeline::JointStatusProtoName(j.joint_status())));
  }
  if (j.curve_case() == v1::JointResult::CURVE_NOT_SET) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: status is \"ok\" but no curve (affine or rational) is set", label));
  }
  const v1::RationalCurve& r = j.rational();
  if (j.has_rational() && (r.p_size() != 4 || r.q_size() != 2)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: rational curve has %d p and %d q coefficients; need 4 (p1..p4) and 2 (q1, q2)", label,
        r.p_size(), r.q_size()));
  }
  for (const auto& [field, v] : PaperParams(j)) {
    if (!std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrFormat("%s: parameter %s is %g", label, field, v));
    }
  }
  // Gain 0 is proto3's default: more likely an unset field than a calibration
  // that maps every raw to one angle. Guessing 1 could hide a real bug.
  if (j.correction_gain() == 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: correction_gain is 0 (the identity correction is gain 1)", label));
  }
  FittedCurve c;
  if (j.has_affine()) {
    c.fit.kind = SensorKind::kPotentiometer;
    c.fit.affine = {j.affine().slope_rad_per_count(), j.affine().offset_rad()};
  } else {
    if (!(r.sigma() > 0) || !(r.raw_max() > r.raw_min())) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: rational curve needs sigma > 0 and raw_min < raw_max (sigma %g, raw %g..%g)", label,
          r.sigma(), r.raw_min(), r.raw_max()));
    }
    c.fit.kind = SensorKind::kHall;
    c.fit.rational = {r.mu(),           r.sigma(),   {r.p(0), r.p(1), r.p(2), r.p(3)},
                      {r.q(0), r.q(1)}, r.raw_min(), r.raw_max()};
    // A root of the denominator is a pole: the curve would be garbage.
    if (!c.fit.rational.DenominatorPositive()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: rational curve's denominator x^2 + q1 x + q2 reaches %g on raw %g..%g (a pole); "
          "it must stay positive",
          label, c.fit.rational.MinDenominator(r.raw_min(), r.raw_max()), r.raw_min(),
          r.raw_max()));
    }
  }
  c.fit.raw_min = j.raw_min();
  c.fit.raw_max = j.raw_max();
  c.correction_offset_rad = j.correction_offset_rad();
  c.correction_gain = j.correction_gain();
  return c;
}

}  // namespace calib::fit
