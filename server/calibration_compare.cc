#include "server/calibration_compare.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"

namespace calib::server {
namespace {

using Curve = std::vector<std::pair<double, double>>;  // (raw, value), sorted by raw

// Linear interpolation, held constant past the ends.
double At(const Curve& curve, double raw) {
  auto it = std::lower_bound(curve.begin(), curve.end(), std::make_pair(raw, -HUGE_VAL));
  if (it == curve.begin()) return it->second;
  if (it == curve.end()) return curve.back().second;
  const auto& [r1, v1] = *it;
  const auto& [r0, v0] = *(it - 1);
  return r1 == r0 ? v1 : v0 + (v1 - v0) * (raw - r0) / (r1 - r0);
}

Curve AngleCurve(const v1::JointResult& j) {
  Curve c;
  for (const v1::CalibrationPoint& p : j.curve_points()) c.emplace_back(p.raw(), p.angle_deg());
  std::sort(c.begin(), c.end());
  return c;
}

Curve SigmaCurve(const v1::JointResult& j) {
  Curve c;
  for (const v1::SigmaPoint& p : j.sigma_band()) c.emplace_back(p.raw(), p.sigma_deg());
  std::sort(c.begin(), c.end());
  return c;
}

double SigmaAt(const v1::JointResult& j, const Curve& band, double raw) {
  const double band_deg = band.empty() ? 0.0 : At(band, raw);
  return std::hypot(band_deg, j.zero_sigma_deg());
}

v1::JointComparison Compare(const v1::JointResult& a, const v1::JointResult& b,
                            double threshold_sigma) {
  v1::JointComparison out;
  out.set_joint(a.joint());
  auto not_comparable = [&](std::string reason) {
    out.set_verdict(v1::JointComparison::NOT_COMPARABLE);
    out.set_reason(std::move(reason));
    return out;
  };
  for (const auto& [side, j] : {std::pair{"a", &a}, std::pair{"b", &b}}) {
    if (j->joint_status() != v1::JOINT_OK) {
      return not_comparable(absl::StrCat(side, " did not fit it (",
                                         v1::JointStatus_Name(j->joint_status()), ")"));
    }
    if (j->curve_points_size() < 2) return not_comparable(absl::StrCat(side, " has no curve"));
  }
  const double lo = std::max(a.raw_min(), b.raw_min());
  const double hi = std::min(a.raw_max(), b.raw_max());
  if (!(hi > lo)) {
    return not_comparable(absl::StrCat("the raw ranges ", a.raw_min(), "..", a.raw_max(), " and ",
                                       b.raw_min(), "..", b.raw_max(), " do not overlap"));
  }
  out.set_shared_raw_min(lo);
  out.set_shared_raw_max(hi);
  const Curve ca = AngleCurve(a), cb = AngleCurve(b), sa = SigmaCurve(a), sb = SigmaCurve(b);
  double max_diff = -1, max_z = 0;
  for (int i = 0; i < kComparePoints; ++i) {
    const double raw = lo + (hi - lo) * i / (kComparePoints - 1);
    const double diff = std::abs(At(cb, raw) - At(ca, raw));
    const double sigma = std::max(kMinCombinedSigmaDeg,
                                  std::hypot(SigmaAt(a, sa, raw), SigmaAt(b, sb, raw)));
    if (diff > max_diff) {
      max_diff = diff;
      out.set_max_difference_deg(diff);
      out.set_at_raw(raw);
      out.set_combined_sigma_deg(sigma);
    }
    max_z = std::max(max_z, diff / sigma);
  }
  out.set_max_z(max_z);
  out.set_verdict(max_z > threshold_sigma ? v1::JointComparison::CHANGED
                                          : v1::JointComparison::UNCHANGED);
  return out;
}

}  // namespace

v1::CompareCalibrationsResponse CompareResults(const v1::CalibrationResult& a,
                                               const v1::CalibrationResult& b,
                                               double threshold_sigma) {
  v1::CompareCalibrationsResponse response;
  absl::flat_hash_map<std::string, const v1::JointResult*> in_b;
  for (const v1::JointResult& j : b.joints()) in_b[j.joint()] = &j;
  absl::flat_hash_map<std::string, bool> in_a;
  for (const v1::JointResult& j : a.joints()) {
    in_a[j.joint()] = true;
    auto it = in_b.find(j.joint());
    if (it == in_b.end()) {
      v1::JointComparison* c = response.add_joints();
      c->set_joint(j.joint());
      c->set_verdict(v1::JointComparison::NOT_COMPARABLE);
      c->set_reason("b has no such joint");
      continue;
    }
    *response.add_joints() = Compare(j, *it->second, threshold_sigma);
  }
  for (const v1::JointResult& j : b.joints()) {
    if (in_a.contains(j.joint())) continue;
    v1::JointComparison* c = response.add_joints();
    c->set_joint(j.joint());
    c->set_verdict(v1::JointComparison::NOT_COMPARABLE);
    c->set_reason("a has no such joint");
  }
  for (const v1::JointComparison& c : response.joints()) {
    switch (c.verdict()) {
      case v1::JointComparison::CHANGED:
        response.set_changed(response.changed() + 1);
        break;
      case v1::JointComparison::UNCHANGED:
        response.set_unchanged(response.unchanged() + 1);
        break;
      default:
        response.set_not_comparable(response.not_comparable() + 1);
    }
  }
  return response;
}

v1::CalibrationResult ManualTablesAsResult(const v1::RobotConfig& config) {
  v1::CalibrationResult result;
  for (const v1::JointSensor& sensor : config.sensors()) {
    v1::JointResult* j = result.add_joints();
    j->set_joint(sensor.joint());
    j->set_kind(sensor.kind());
    if (sensor.manual_calibration_size() < 2) {
      j->set_joint_status(v1::JOINT_FIT_FAILED);
      continue;
    }
    j->set_joint_status(v1::JOINT_OK);
    double lo = INFINITY, hi = -INFINITY;
    for (const v1::CalibrationPoint& p : sensor.manual_calibration()) {
      *j->add_curve_points() = p;
      lo = std::min(lo, p.raw());
      hi = std::max(hi, p.raw());
    }
    j->set_raw_min(lo);
    j->set_raw_max(hi);
  }
  return result;
}

}  // namespace calib::server
