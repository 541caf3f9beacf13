#include "calib/fit/sensor_fit.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>

#include "absl/strings/str_format.h"

namespace calib::fit {
namespace {

constexpr double kDegPerRad = 180.0 / M_PI;
// Keeps the parametrised denominator (x - c)^2 + e^2 + floor away from zero
// even when e -> 0, so a near-pole can never be fitted to a cluster of spikes.
constexpr double kDenominatorFloor = 1e-3;
// Points of the start curve sampled for the rational model's initial LS fit.
constexpr int kStartSamples = 64;
// Sampling used to check the fitted curve (finite, bounded, monotonic).
constexpr int kCheckSamples = 256;
// Pass 1 fits the rational form between the raw quantiles 3% and 97% only:
// spikes beyond the true raw range sit in the tails, and a rational form free
// there would bend to pass through them. Legitimate tail samples stay within
// the outlier threshold of the linear extension and come back in pass 2.
constexpr double kPass1Trim = 0.02;
// ...but where the linear extension is shallow, a spike far beyond the range
// can still land within the outlier threshold of it; pass 2 therefore also
// drops samples more than this fraction of the trimmed raw span beyond it.
constexpr double kTailMarginFraction = 0.1;
// Pass 1 of the rational fit runs on at most this many samples (an even
// subset): it only finds the inliers and pass 2's start. On engine_bench's
// 2-minute seed 7 (4688 samples per joint) this and pass 2's warm start cut
// the Hall fits' samples x iterations ~3x at unchanged error (worst Hall
// joint 0.161 deg before and after).
constexpr int kPass1MaxSamples = 1500;

double Weight(const SensorFitOptions& o, double r_deg) {
  const double s = o.loss_scale_deg;
  const double a = std::abs(r_deg);
  if (o.loss == RobustLoss::kHuber) return a <= s ? 1.0 : s / a;
  return 1.0 / (1.0 + (r_deg / s) * (r_deg / s));
}

// Robust affine fit by IRLS; raw is centred for conditioning.
absl::StatusOr<SensorFit> FitAffine(const std::vector<double>& raw, const std::vector<double>& y,
                                    const SensorFitOptions& o) {
  const size_t n = raw.size();
  const double mean = std::accumulate(raw.begin(), raw.end(), 0.0) / n;
  std::vector<double> w(n, 1.0);
  double a = 0, b = 0;  // y = a * (raw - mean) + b
  int it = 0;
  for (; it < o.max_iterations; ++it) {
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (size_t i = 0; i < n; ++i) {
      const double x = raw[i] - mean;
      sw += w[i], sx += w[i] * x, sy += w[i] * y[i], sxx += w[i] * x * x, sxy += w[i] * x * y[i];
    }
    const double det = sw * sxx - sx * sx;
    if (!(det > 0) || !std::isfinite(det)) {
      return absl::FailedPreconditionError(
          "affine fit diverged: singular weighted normal equations");
    }
    const double na = (sw * sxy - sx * sy) / det;
    const double nb = (sy - na * sx) / sw;
    const bool done = it > 0 && std::abs(na - a) * 4096 * kDegPerRad < 1e-9 &&
                      std::abs(nb - b) * kDegPerRad < 1e-9;
    a = na, b = nb;
    if (done) break;
    for (size_t i = 0; i < n; ++i) w[i] = Weight(o, (a * (raw[i] - mean) + b - y[i]) * kDegPerRad);
  }
  SensorFit f;
  f.kind = SensorKind::kPotentiometer;
  f.affine = {a, b - a * mean};
  f.iterations = it;
  return f;
}

// The parametrised rational form and its x-derivative at x.
template <typename T>
void Rational(const T* p, const T* ce, double x, T* value, T* slope) {
  const T num = ((p[0] * x + p[1]) * x + p[2]) * x + p[3];
  const T dnum = (3.0 * p[0] * x + 2.0 * p[1]) * x + p[2];
  const T d = T(x) - ce[0];
  const T den = d * d + ce[1] * ce[1] + kDenominatorFloor;
  const T dden = 2.0 * d;
  *value = num / den;
  *slope = (dnum * den - num * dden) / (den * den);
}

// Residual (deg) of one sample; beyond [x_lo, x_hi] the model continues
// linearly, exactly as RationalHallModel::AngleRadFromRaw does, so samples
// there (spikes, in pass 1) cannot bend the rational form.
struct HallResidual {
  double x, y_rad, x_lo, x_hi;
  template <typename T>
  bool operator()(const T* p, const T* ce, T* r) const {
    T v, dv;
    const double at = std::clamp(x, x_lo, x_hi);
    Rational(p, ce, at, &v, &dv);
    r[0] = (v + (x - at) * dv - y_rad) * kDegPerRad;
    return true;
  }
};

// Raw value at quantile f of `sorted` (f in [0, 1]).
double Quantile(const std::vector<double>& sorted, double f) {
  return sorted[static_cast<size_t>(std::lround(f * (sorted.size() - 1)))];
}

// The parameters (p, c, e) of `from`'s rational form re-expressed in the
// normalisation (mu, sigma) of `to`: with x = a x' + b the numerator is
// expanded in x' and numerator and denominator are divided by a^2, so that
// the denominator is monic again. Only a start: where the new e^2 would fall
// below 0 (the floor does not scale) it is clamped.
void Renormalised(const RationalHallModel& from, const RationalHallModel& to, double p[4],
                  double ce[2]) {
  const double a = to.sigma / from.sigma;
  const double b = (to.mu - from.mu) / from.sigma;
  // (a x' + b)^k for k = 0..3, coefficients highest power first, padded to 4.
  double num[4] = {0, 0, 0, 0};
  for (int k = 0; k <= 3; ++k) {
    const double coefficient = from.p[3 - k];  // of x^k
    // binomial expansion of (a x' + b)^k
    double binom = 1;
    for (int j = 0; j <= k; ++j) {  // term a^j b^(k-j) x'^j
      num[3 - j] += coefficient * binom * std::pow(a, j) * std::pow(b, k - j);
      binom = binom * (k - j) / (j + 1);
    }
  }
  const double q0 = (2 * a * b + from.q[0] * a) / (a * a);
  const double q1 = (b * b + from.q[0] * b + from.q[1]) / (a * a);
  for (int k = 0; k < 4; ++k) p[k] = num[k] / (a * a);
  ce[0] = -q0 / 2;
  ce[1] = std::sqrt(std::max(0.0, q1 - ce[0] * ce[0] - kDenominatorFloor));
}

// The rational form is fitted over the raw range between the quantiles
// trim and 1 - trim of `raw` (mu, sigma from the samples inside it); samples
// beyond it see the linear extension. Starts from `warm` (pass 2 starts from
// pass 1's fit, a few iterations from its optimum) or else from the LS fit
// of the rational form to the start curve.
absl::StatusOr<SensorFit> FitRational(const std::vector<double>& raw, const std::vector<double>& y,
                                      const SensorFitOptions& o,
                                      const PiecewiseLinearCalibration* start, double trim,
                                      const RationalHallModel* warm) {
  const size_t n = raw.size();
  RationalHallModel m;
  {
    std::vector<double> sorted = raw;
    std::sort(sorted.begin(), sorted.end());
    m.raw_min = Quantile(sorted, trim);
    m.raw_max = Quantile(sorted, 1 - trim);
    double sum = 0, sum2 = 0;
    int k = 0;
    for (double r : raw) {
      if (r < m.raw_min || r > m.raw_max) continue;
      sum += r, sum2 += r * r, ++k;
    }
    m.mu = sum / k;
    m.sigma = std::sqrt(std::max(0.0, sum2 / k - m.mu * m.mu));
  }
  if (!(m.sigma > 0)) return absl::FailedPreconditionError("rational fit: raw values do not vary");

  double p[4];
  double ce[2] = {0.0, 1.0};  // denominator x^2 + 1 (+ floor) to start
  if (warm != nullptr) {
    Renormalised(*warm, m, p, ce);
  } else {
    // Start curve: the manual table, else the robust affine fit of the data.
    AffineModel affine;
    if (start == nullptr) {
      absl::StatusOr<SensorFit> af = FitAffine(raw, y, o);
      if (!af.ok()) return af.status();
      affine = af->affine;
    }
    Eigen::MatrixXd A(kStartSamples, 4);
    Eigen::VectorXd rhs(kStartSamples);
    for (int k = 0; k < kStartSamples; ++k) {
      const double r = m.raw_min + (m.raw_max - m.raw_min) * k / (kStartSamples - 1);
      const double x = m.X(r);
      const double den = x * x + 1 + kDenominatorFloor;
      A.row(k) << x * x * x / den, x * x / den, x / den, 1 / den;
      rhs(k) = start != nullptr ? start->AngleRadFromRaw(r) : affine.AngleRadFromRaw(r);
    }
    const Eigen::Vector4d p0 = A.colPivHouseholderQr().solve(rhs);
    for (int k = 0; k < 4; ++k) p[k] = p0(k);
  }
  for (double v : p) {
    if (!std::isfinite(v)) return absl::FailedPreconditionError("rational fit: start not finite");
  }

  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  std::unique_ptr<ceres::LossFunction> loss;
  if (o.loss == RobustLoss::kHuber) {
    loss = std::make_unique<ceres::HuberLoss>(o.loss_scale_deg);
  } else {
    loss = std::make_unique<ceres::CauchyLoss>(o.loss_scale_deg);
  }
  for (size_t i = 0; i < n; ++i) {
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<HallResidual, 1, 4, 2>(
            new HallResidual{m.X(raw[i]), y[i], m.X(m.raw_min), m.X(m.raw_max)}),
        loss.get(), p, ce);
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = o.max_iterations;
  so.num_threads = 1;
  // Near the minimum a step of d standard errors changes the cost (about
  // n/2 in the loss's units) by d^2/2, so a relative decrease below
  // resolution_sigma^2 / n is one the noise cannot resolve.
  so.function_tolerance = o.resolution_sigma * o.resolution_sigma / static_cast<double>(n);
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  if (!summary.IsSolutionUsable()) {
    return absl::FailedPreconditionError(
        absl::StrFormat("rational fit diverged: Ceres: %s", summary.message));
  }
  m.p = {p[0], p[1], p[2], p[3]};
  m.q = {-2 * ce[0], ce[0] * ce[0] + ce[1] * ce[1] + kDenominatorFloor};
  SensorFit f;
  f.kind = SensorKind::kHall;
  f.rational = m;
  f.iterations = static_cast<int>(summary.iterations.size());
  if (summary.termination_type == ceres::NO_CONVERGENCE) {
    f.warnings.push_back(
        absl::StrFormat("not_converged: Ceres stopped after %d iterations", f.iterations));
  }
  return f;
}

// Checks a fitted curve over its raw range: finite, within +-2 pi, and (for
// the rational model) a positive denominator. Adds "not_monotonic" if so.
absl::Status CheckCurve(SensorFit* f, double raw_lo, double raw_hi) {
  if (f->kind == SensorKind::kHall) {
    const RationalHallModel& m = f->rational;
    for (double v : {m.p[0], m.p[1], m.p[2], m.p[3], m.q[0], m.q[1]}) {
      if (!std::isfinite(v))
        return absl::FailedPreconditionError("fit diverged: non-finite coefficient");
    }
    const double dmin = m.MinDenominator(raw_lo, raw_hi);
    if (!(dmin > 0)) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "fit diverged: denominator reaches %g over raw [%g, %g]", dmin, raw_lo, raw_hi));
    }
  }
  double prev = 0, sign = 0;
  bool monotonic = true;
  for (int k = 0; k < kCheckSamples; ++k) {
    const double r = raw_lo + (raw_hi - raw_lo) * k / (kCheckSamples - 1);
    const double v = f->AngleRadFromRaw(r);
    if (!std::isfinite(v) || std::abs(v) > 2 * M_PI) {
      return absl::FailedPreconditionError(
          absl::StrFormat("fit diverged: curve gives %g rad at raw %g", v, r));
    }
    if (k > 0) {
      const double d = v - prev;
      if (sign == 0) sign = d;
      if (d * sign < 0) monotonic = false;
    }
    prev = v;
  }
  if (!monotonic)
    f->warnings.push_back("not_monotonic: the curve turns over the covered raw range");
  return absl::OkStatus();
}

absl::StatusOr<SensorFit> FitOnce(SensorKind kind, const std::vector<double>& raw,
                                  const std::vector<double>& y, const SensorFitOptions& o,
                                  const PiecewiseLinearCalibration* start, double trim,
                                  const RationalHallModel* warm = nullptr) {
  absl::StatusOr<SensorFit> f = kind == SensorKind::kHall ? FitRational(raw, y, o, start, trim, warm)
                                                          : FitAffine(raw, y, o);
  if (!f.ok()) return f;
  const auto [lo, hi] = std::minmax_element(raw.begin(), raw.end());
  const bool hall = kind == SensorKind::kHall;
  if (absl::Status s =
          CheckCurve(&*f, hall ? f->rational.raw_min : *lo, hall ? f->rational.raw_max : *hi);
      !s.ok()) {
    return s;
  }
  return f;
}

}  // namespace

absl::Status SensorFitOptions::Validate() const {
  auto bad = [](const char* field, double v, const char* rule) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SensorFitOptions.%s = %g: must be %s", field, v, rule));
  };
  if (!(loss_scale_deg > 0) || !std::isfinite(loss_scale_deg)) {
    return bad("loss_scale_deg", loss_scale_deg, "finite and > 0");
  }
  if (!(outlier_threshold_deg >= loss_scale_deg) || !std::isfinite(outlier_threshold_deg)) {
    return bad("outlier_threshold_deg", outlier_threshold_deg, "finite and >= loss_scale_deg");
  }
  if (max_iterations < 1) return bad("max_iterations", max_iterations, ">= 1");
  if (!(resolution_sigma > 0) || !std::isfinite(resolution_sigma)) {
    return bad("resolution_sigma", resolution_sigma, "finite and > 0");
  }
  if (min_samples < 8) return bad("min_samples", min_samples, ">= 8");
  if (!(min_raw_span_counts > 0) || !std::isfinite(min_raw_span_counts)) {
    return bad("min_raw_span_counts", min_raw_span_counts, "finite and > 0");
  }
  if (!(min_covered_range_fraction >= 0 && min_covered_range_fraction <= 1)) {
    return bad("min_covered_range_fraction", min_covered_range_fraction, "in [0, 1]");
  }
  return absl::OkStatus();
}

double SensorFit::AngleRadFromRaw(double raw) const {
  return kind == SensorKind::kHall ? rational.AngleRadFromRaw(raw) : affine.AngleRadFromRaw(raw);
}

std::vector<CalibrationPoint> SensorFit::Curve(int n) const {
  n = std::max(n, 2);
  std::vector<CalibrationPoint> out;
  for (int k = 0; k < n; ++k) {
    const double r = raw_min + (raw_max - raw_min) * k / (n - 1);
    out.push_back({r, AngleRadFromRaw(r) * kDegPerRad});
  }
  return out;
}

absl::StatusOr<SensorFit> FitSensor(SensorKind kind, const std::vector<double>& raw,
                                    const std::vector<double>& angle_rad,
                                    const FitJointRange& joint_range,
                                    const SensorFitOptions& options,
                                    const PiecewiseLinearCalibration* start) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (raw.size() != angle_rad.size()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("raw has %d values but angle_rad has %d", raw.size(), angle_rad.size()));
  }
  if (!std::isfinite(joint_range.lower_rad) || !std::isfinite(joint_range.upper_rad) ||
      !(joint_range.lower_rad < joint_range.upper_rad)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("joint range [%g, %g] rad is not a finite interval with lower < upper",
                        joint_range.lower_rad, joint_range.upper_rad));
  }
  for (size_t i = 0; i < raw.size(); ++i) {
    if (!std::isfinite(raw[i]) || !std::isfinite(angle_rad[i])) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "sample %d is not finite (raw %g, angle %g rad)", i, raw[i], angle_rad[i]));
    }
  }
  const int n = static_cast<int>(raw.size());
  if (n < options.min_samples) {
    return absl::FailedPreconditionError(
        absl::StrFormat("too few samples: %d, options.min_samples is %d", n, options.min_samples));
  }
  {
    // Percentiles, not min/max: one spike must not make a still joint "move".
    std::vector<double> sorted = raw;
    std::sort(sorted.begin(), sorted.end());
    const double span = sorted[static_cast<size_t>(std::ceil(0.99 * (n - 1)))] -
                        sorted[static_cast<size_t>(std::floor(0.01 * (n - 1)))];
    if (span < options.min_raw_span_counts) {
      return absl::FailedPreconditionError(
          absl::StrFormat("joint never moved: raw span (1st-99th percentile) is %g counts, below "
                          "options.min_raw_span_counts %g",
                          span, options.min_raw_span_counts));
    }
  }

  // Pass 1 on everything, pass 2 on pass 1's inliers.
  // Pass 1 only finds the inliers and pass 2's start: for the rational form,
  // which takes ~100 iterations from the start curve, an even subset does.
  std::vector<double> pass1_raw, pass1_angle;
  const int pass1_stride =
      kind == SensorKind::kHall ? (n + kPass1MaxSamples - 1) / kPass1MaxSamples : 1;
  for (int i = 0; i < n; i += pass1_stride) {
    pass1_raw.push_back(raw[i]);
    pass1_angle.push_back(angle_rad[i]);
  }
  absl::StatusOr<SensorFit> first =
      FitOnce(kind, pass1_raw, pass1_angle, options, start, kPass1Trim);
  if (!first.ok()) return first.status();
  std::vector<double> in_raw, in_angle;
  double keep_lo = -INFINITY, keep_hi = INFINITY;
  if (kind == SensorKind::kHall) {
    const double margin = kTailMarginFraction * (first->rational.raw_max - first->rational.raw_min);
    keep_lo = first->rational.raw_min - margin;
    keep_hi = first->rational.raw_max + margin;
  }
  for (int i = 0; i < n; ++i) {
    if (raw[i] >= keep_lo && raw[i] <= keep_hi &&
        std::abs(first->AngleRadFromRaw(raw[i]) - angle_rad[i]) * kDegPerRad <=
            options.outlier_threshold_deg) {
      in_raw.push_back(raw[i]);
      in_angle.push_back(angle_rad[i]);
    }
  }
  if (static_cast<int>(in_raw.size()) < options.min_samples) {
    return absl::FailedPreconditionError(
        absl::StrFormat("too few inliers: %d of %d samples within %g deg of the first fit, "
                        "options.min_samples is %d",
                        in_raw.size(), n, options.outlier_threshold_deg, options.min_samples));
  }
  absl::StatusOr<SensorFit> fit =
      FitOnce(kind, in_raw, in_angle, options, start, 0.0,
              kind == SensorKind::kHall ? &first->rational : nullptr);
  if (!fit.ok()) return fit.status();

  const auto [rlo, rhi] = std::minmax_element(in_raw.begin(), in_raw.end());
  fit->raw_min = *rlo;
  fit->raw_max = *rhi;
  fit->num_samples = n;
  double ss_in = 0, ss_all = 0;
  int inliers = 0;
  double amin = INFINITY, amax = -INFINITY;
  for (int i = 0; i < n; ++i) {
    const double r = (fit->AngleRadFromRaw(raw[i]) - angle_rad[i]) * kDegPerRad;
    ss_all += r * r;
    if (raw[i] >= keep_lo && raw[i] <= keep_hi && std::abs(r) <= options.outlier_threshold_deg) {
      ss_in += r * r;
      ++inliers;
      amin = std::min(amin, angle_rad[i]);
      amax = std::max(amax, angle_rad[i]);
    }
  }
  fit->num_inliers = inliers;
  fit->inlier_fraction = static_cast<double>(inliers) / n;
  fit->residual_rms_all_deg = std::sqrt(ss_all / n);
  fit->residual_rms_deg = inliers > 0 ? std::sqrt(ss_in / inliers) : 0;
  if (inliers > 0) {
    const double lo = std::max(amin, joint_range.lower_rad);
    const double hi = std::min(amax, joint_range.upper_rad);
    fit->covered_range_fraction =
        std::max(0.0, hi - lo) / (joint_range.upper_rad - joint_range.lower_rad);
  }
  if (fit->covered_range_fraction < options.min_covered_range_fraction) {
    fit->warnings.push_back(
        absl::StrFormat("low_coverage: %.2f of the joint range", fit->covered_range_fraction));
  }
  return fit;
}

}  // namespace calib::fit
