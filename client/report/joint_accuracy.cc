#include "client/report/joint_accuracy.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace calib::report {

const char* VerdictName(Verdict verdict) {
  switch (verdict) {
    case Verdict::kNotFitted:
      return "not_fitted";
    case Verdict::kNoBand:
      return "no_band";
    case Verdict::kNoManual:
      return "no_manual";
    case Verdict::kNoSharedRange:
      return "no_shared_range";
    case Verdict::kNewRecommended:
      return "new_recommended";
    case Verdict::kBandTooWide:
      return "band_too_wide";
    case Verdict::kMarginal:
      return "marginal";
    case Verdict::kNoMeasurableDifference:
      return "no_measurable_difference";
  }
  return "unknown";
}

double SigmaAtRaw(const calib::v1::JointResult& j, double raw) {
  const auto& band = j.sigma_band();
  for (int i = 0; i + 1 < band.size(); ++i) {
    const double r0 = band[i].raw(), r1 = band[i + 1].raw();
    if (raw < r0 || raw > r1) continue;
    if (!(r1 > r0)) return band[i].sigma_deg();
    const double f = (raw - r0) / (r1 - r0);
    return band[i].sigma_deg() + f * (band[i + 1].sigma_deg() - band[i].sigma_deg());
  }
  if (band.size() == 1 && raw == band[0].raw()) return band[0].sigma_deg();
  return std::numeric_limits<double>::quiet_NaN();
}

JointAccuracy AssessJoint(const calib::v1::JointResult& j,
                          const fit::PiecewiseLinearCalibration* manual,
                          const fit::FittedCurve* fresh, const VerdictThresholds& t) {
  JointAccuracy a;
  if (j.joint_status() != v1::JOINT_OK || fresh == nullptr) {
    a.text = "kept its manual calibration: no verdict";
    return a;
  }
  if (j.sigma_band_size() == 0) {
    a.verdict = Verdict::kNoBand;
    a.text = "no 1-sigma band (uncertainty unavailable): no verdict";
    return a;
  }
  const bool too_wide = j.sigma_rms_deg() > t.max_band_rms_deg;
  const std::string wide_text =
      absl::StrFormat("band wider than %.1f deg (%.2f deg RMS): recalibrate with more range",
                      t.max_band_rms_deg, j.sigma_rms_deg());
  auto without_comparison = [&](Verdict v, std::string text) {
    a.verdict = too_wide ? Verdict::kBandTooWide : v;
    a.text = too_wide ? wide_text : std::move(text);
    return a;
  };
  if (manual == nullptr) return without_comparison(Verdict::kNoManual, "no manual table to compare with");

  a.shared_raw_min = std::max(j.raw_min(), manual->raw_min());
  a.shared_raw_max = std::min(j.raw_max(), manual->raw_max());
  double sum_z2 = 0, z_max = 0;
  for (const calib::v1::SigmaPoint& p : j.sigma_band()) {
    if (p.raw() < a.shared_raw_min || p.raw() > a.shared_raw_max || !(p.sigma_deg() > 0)) continue;
    const double z =
        std::abs(manual->AngleDegFromRaw(p.raw()) - fresh->AngleDegFromRaw(p.raw())) / p.sigma_deg();
    sum_z2 += z * z;
    z_max = std::max(z_max, z);
    ++a.points;
  }
  const double covered = j.raw_max() - j.raw_min();
  const double shared = a.shared_raw_max - a.shared_raw_min;
  if (a.points < 2 || !(shared >= t.min_shared_fraction * covered)) {
    return without_comparison(
        Verdict::kNoSharedRange,
        absl::StrFormat("the manual table covers %.0f%% of the data's raw range: no comparison",
                        std::max(0.0, covered > 0 ? 100 * shared / covered : 0.0)));
  }
  a.z_rms = std::sqrt(sum_z2 / a.points);
  a.z_max = z_max;
  if (a.z_rms >= t.recommend_z_rms) {
    a.verdict = Verdict::kNewRecommended;
    a.text = absl::StrFormat("manual differs by %.1fσ RMS (up to %.1fσ): new calibration recommended",
                             a.z_rms, a.z_max);
  } else if (too_wide) {
    a.verdict = Verdict::kBandTooWide;
    a.text = wide_text;
  } else if (a.z_rms < t.no_difference_z_rms) {
    a.verdict = Verdict::kNoMeasurableDifference;
    a.text = absl::StrFormat("manual within %.1fσ RMS (up to %.1fσ): no measurable difference",
                             a.z_rms, a.z_max);
  } else {
    a.verdict = Verdict::kMarginal;
    a.text = absl::StrFormat(
        "manual differs by %.1fσ RMS (up to %.1fσ): marginal, new calibration not clearly better",
        a.z_rms, a.z_max);
  }
  return a;
}

}  // namespace calib::report
