#include "calib/sim/sensors.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kDegToRad = M_PI / 180.0;

absl::Status Bad(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(
      absl::StrFormat("TrueSensorOptions.%s = %g: %s", field, value, rule));
}

bool Finite(double v) { return std::isfinite(v); }

double CurveDeg(const TrueSensor::Params& p, double deg) {
  const double x = deg - p.a0_deg;
  return p.c + p.a * std::tanh(x / p.w_deg) + p.b * x;
}

// Scales the curve's swing down if the joint range does not fit inside the
// usable band, then shifts it inside. The curve is monotonic, so its extremes
// over the range are at the ends.
void FitIntoBand(double lo_deg, double hi_deg, double margin, TrueSensor::Params* p) {
  const double band_lo = margin;
  const double band_hi = kRawMax - margin;
  double r1 = CurveDeg(*p, lo_deg);
  double r2 = CurveDeg(*p, hi_deg);
  const double swing = std::abs(r2 - r1);
  if (swing > band_hi - band_lo) {
    const double k = (band_hi - band_lo) / swing;
    p->a *= k;
    p->b *= k;
    r1 = CurveDeg(*p, lo_deg);
    r2 = CurveDeg(*p, hi_deg);
  }
  const double rmin = std::min(r1, r2);
  const double rmax = std::max(r1, r2);
  if (rmin < band_lo) p->c += band_lo - rmin;
  if (rmax > band_hi) p->c -= rmax - band_hi;
}

// Least squares of raw ~ basis * coef for up to 3 basis columns.
Eigen::VectorXd Solve(const Eigen::MatrixXd& basis, const Eigen::VectorXd& raw) {
  return basis.colPivHouseholderQr().solve(raw);
}

// Fits raw = c + s * deg to a table.
TrueSensor::Params FitPotentiometer(const std::vector<CalibrationPoint>& table) {
  const int n = static_cast<int>(table.size());
  Eigen::MatrixXd basis(n, 2);
  Eigen::VectorXd raw(n);
  for (int i = 0; i < n; ++i) {
    basis(i, 0) = 1;
    basis(i, 1) = table[i].angle_deg;
    raw(i) = table[i].raw;
  }
  const Eigen::VectorXd coef = Solve(basis, raw);
  TrueSensor::Params p;
  p.kind = SensorKind::kPotentiometer;
  p.c = coef(0);
  p.b = coef(1);
  return p;
}

// Fits the tanh-plus-linear curve to a table: grid over (a0, w), linear least
// squares for (c, A, b) at each, keeping A and b of one sign and b carrying at
// least min_linear of the swing (so the curve never goes flat).
TrueSensor::Params FitHall(const std::vector<CalibrationPoint>& table, double min_linear) {
  const int n = static_cast<int>(table.size());
  double tmin = table[0].angle_deg, tmax = tmin;
  for (const auto& pt : table) {
    tmin = std::min(tmin, pt.angle_deg);
    tmax = std::max(tmax, pt.angle_deg);
  }
  const double span = std::max(tmax - tmin, 1.0);
  Eigen::VectorXd raw(n);
  for (int i = 0; i < n; ++i) raw(i) = table[i].raw;
  const TrueSensor::Params linear = FitPotentiometer(table);
  const double swing = std::abs(linear.b) * span;
  const double sign = linear.b >= 0 ? 1.0 : -1.0;

  TrueSensor::Params best = linear;
  best.kind = SensorKind::kHall;
  best.a0_deg = 0.5 * (tmin + tmax);
  best.w_deg = span;
  best.a = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int ia = 0; ia <= 24; ++ia) {
    const double a0 = tmin - 0.2 * span + 1.4 * span * ia / 24.0;
    for (int iw = 0; iw <= 20; ++iw) {
      const double w = span * (0.25 + 1.25 * iw / 20.0);
      Eigen::MatrixXd basis(n, 3);
      for (int i = 0; i < n; ++i) {
        const double x = table[i].angle_deg - a0;
        basis(i, 0) = 1;
        basis(i, 1) = std::tanh(x / w);
        basis(i, 2) = x;
      }
      Eigen::VectorXd coef = Solve(basis, raw);
      const double b_min = min_linear * swing / span;
      if (!(coef(1) * sign >= 0) || !(coef(2) * sign >= b_min)) {
        // Constrained refit: b fixed at its floor, (c, A) free.
        const double b = sign * b_min;
        Eigen::VectorXd rest = raw - b * basis.col(2);
        Eigen::VectorXd ca = Solve(basis.leftCols(2), rest);
        if (!(ca(1) * sign >= 0)) continue;
        coef = Eigen::Vector3d(ca(0), ca(1), b);
      }
      const double cost = (basis * coef - raw).squaredNorm();
      if (cost < best_cost) {
        best_cost = cost;
        best.c = coef(0);
        best.a = coef(1);
        best.b = coef(2);
        best.a0_deg = a0;
        best.w_deg = w;
      }
    }
  }
  return best;
}

TrueSensor::Params RandomCurve(SensorKind kind, double lo_deg, double hi_deg,
                               const TrueSensorOptions& o, std::mt19937_64& rng) {
  const double span = hi_deg - lo_deg;
  const double sign = Uniform01(rng) < 0.5 ? -1.0 : 1.0;
  TrueSensor::Params p;
  p.kind = kind;
  p.a0_deg = 0.5 * (lo_deg + hi_deg);
  if (kind == SensorKind::kPotentiometer) {
    // Truncated at 3 sigma: a pot far off its nominal gain would be rejected.
    p.b = sign * o.pot_slope_counts_per_deg *
          (1.0 + o.pot_slope_rel_sigma * std::clamp(Gaussian(rng), -3.0, 3.0));
    p.a = 0;
  } else {
    const double s = Uniform(rng, o.hall_swing_min_counts, o.hall_swing_max_counts);
    p.a0_deg += Uniform(rng, -0.15, 0.15) * span;
    p.w_deg = span * Uniform(rng, 0.3, 0.6);
    p.b = sign * o.hall_linear_fraction * s / span;
    const double knee =
        std::tanh((hi_deg - p.a0_deg) / p.w_deg) - std::tanh((lo_deg - p.a0_deg) / p.w_deg);
    p.a = sign * (1.0 - o.hall_linear_fraction) * s / knee;
  }
  // Centre the curve at a random place in the usable band, then make it fit.
  const double r_mid = CurveDeg(p, 0.5 * (lo_deg + hi_deg));
  const double swing = std::abs(CurveDeg(p, hi_deg) - CurveDeg(p, lo_deg));
  const double room = std::max(0.0, kRawMax - 2 * o.raw_margin_counts - swing);
  p.c += (o.raw_margin_counts + 0.5 * swing + Uniform(rng, 0, room)) - r_mid;
  return p;
}

}  // namespace

absl::Status TrueSensorOptions::Validate() const {
  if (!Finite(pot_slope_counts_per_deg) || pot_slope_counts_per_deg <= 0)
    return Bad("pot_slope_counts_per_deg", pot_slope_counts_per_deg, "must be > 0");
  if (!Finite(pot_slope_rel_sigma) || pot_slope_rel_sigma < 0 || pot_slope_rel_sigma > 0.3)
    return Bad("pot_slope_rel_sigma", pot_slope_rel_sigma, "must be in [0, 0.3]");
  if (!Finite(hall_swing_min_counts) || hall_swing_min_counts <= 0)
    return Bad("hall_swing_min_counts", hall_swing_min_counts, "must be > 0");
  if (!Finite(hall_swing_max_counts) || hall_swing_max_counts < hall_swing_min_counts ||
      hall_swing_max_counts > kRawMax)
    return Bad("hall_swing_max_counts", hall_swing_max_counts,
               "must be in [hall_swing_min_counts, 4095]");
  if (!Finite(hall_linear_fraction) || hall_linear_fraction <= 0 || hall_linear_fraction >= 1)
    return Bad("hall_linear_fraction", hall_linear_fraction, "must be in (0, 1)");
  if (!Finite(table_offset_sigma_deg) || table_offset_sigma_deg < 0)
    return Bad("table_offset_sigma_deg", table_offset_sigma_deg, "must be >= 0");
  if (!Finite(table_gain_rel_sigma) || table_gain_rel_sigma < 0 || table_gain_rel_sigma > 0.3)
    return Bad("table_gain_rel_sigma", table_gain_rel_sigma, "must be in [0, 0.3]");
  if (!Finite(raw_margin_counts) || raw_margin_counts < 0 || raw_margin_counts > 1000)
    return Bad("raw_margin_counts", raw_margin_counts, "must be in [0, 1000]");
  if (!Finite(noise_counts) || noise_counts < 0)
    return Bad("noise_counts", noise_counts, "must be >= 0");
  if (!Finite(spike_probability) || spike_probability < 0 || spike_probability > 1)
    return Bad("spike_probability", spike_probability, "must be in [0, 1]");
  if (!Finite(spike_min_counts) || spike_min_counts < 0)
    return Bad("spike_min_counts", spike_min_counts, "must be >= 0");
  if (!Finite(spike_max_counts) || spike_max_counts < spike_min_counts)
    return Bad("spike_max_counts", spike_max_counts, "must be >= spike_min_counts");
  if (!Finite(table_step_deg) || table_step_deg <= 0)
    return Bad("table_step_deg", table_step_deg, "must be > 0");
  return absl::OkStatus();
}

TrueSensor::TrueSensor(std::string joint, JointInterval range, Params params, double noise_counts,
                       double spike_probability, double spike_min_counts, double spike_max_counts)
    : joint_(std::move(joint)),
      range_(range),
      params_(params),
      noise_counts_(noise_counts),
      spike_probability_(spike_probability),
      spike_min_counts_(spike_min_counts),
      spike_max_counts_(spike_max_counts) {}

double TrueSensor::RawFromDeg(double deg) const { return CurveDeg(params_, deg); }

double TrueSensor::RawFromAngle(double angle_rad) const {
  return RawFromDeg(angle_rad * kRadToDeg);
}

double TrueSensor::SlopeCountsPerDeg(double angle_rad) const {
  const double x = angle_rad * kRadToDeg - params_.a0_deg;
  const double t = std::tanh(x / params_.w_deg);
  return params_.a * (1.0 - t * t) / params_.w_deg + params_.b;
}

double TrueSensor::AngleFromRaw(double raw) const {
  if (params_.a == 0) {
    return (params_.a0_deg + (raw - params_.c) / params_.b) * kDegToRad;
  }
  const double lo = range_.lower_rad * kRadToDeg - kInverseMarginDeg;
  const double hi = range_.upper_rad * kRadToDeg + kInverseMarginDeg;
  const double r_lo = RawFromDeg(lo);
  const double r_hi = RawFromDeg(hi);
  const bool increasing = r_hi > r_lo;
  // Beyond the exact domain: extrapolate along the end slope.
  if (increasing ? raw <= r_lo : raw >= r_lo) {
    return (lo + (raw - r_lo) / SlopeCountsPerDeg(lo * kDegToRad)) * kDegToRad;
  }
  if (increasing ? raw >= r_hi : raw <= r_hi) {
    return (hi + (raw - r_hi) / SlopeCountsPerDeg(hi * kDegToRad)) * kDegToRad;
  }
  // Safeguarded Newton on [a, b] with f(a), f(b) of opposite sign.
  double a = lo, b = hi;
  double x = lo + (hi - lo) * (raw - r_lo) / (r_hi - r_lo);
  for (int it = 0; it < 100; ++it) {
    const double f = RawFromDeg(x) - raw;
    if ((f < 0) == increasing) {
      a = x;
    } else {
      b = x;
    }
    const double step = f / SlopeCountsPerDeg(x * kDegToRad);
    double next = x - step;
    if (!(next > std::min(a, b) && next < std::max(a, b))) next = 0.5 * (a + b);
    if (std::abs(next - x) < 1e-12) {
      x = next;
      break;
    }
    x = next;
  }
  return x * kDegToRad;
}

int TrueSensor::Read(double angle_rad, std::mt19937_64& rng, bool* spike) const {
  // A fixed number of draws per reading, whatever the options: changing the
  // spike rate leaves the noise sequence as it was.
  const double noise = Gaussian(rng);
  const double u_spike = Uniform01(rng);
  const double u_size = Uniform01(rng);
  const double u_sign = Uniform01(rng);
  double v = RawFromAngle(angle_rad) + noise_counts_ * noise;
  const bool is_spike = u_spike < spike_probability_;
  if (is_spike) {
    const double size = spike_min_counts_ + (spike_max_counts_ - spike_min_counts_) * u_size;
    v += u_sign < 0.5 ? -size : size;
  }
  if (spike) *spike = is_spike;
  const double r = std::round(v);
  if (!(r > 0)) return 0;  // also NaN
  return r > kRawMax ? kRawMax : static_cast<int>(r);
}

std::vector<CalibrationPoint> TrueSensor::Table(double step_deg) const {
  std::vector<CalibrationPoint> out;
  const double lo = range_.lower_rad * kRadToDeg;
  const double hi = range_.upper_rad * kRadToDeg;
  if (!(step_deg > 0)) return out;
  const int n = static_cast<int>(std::ceil((hi - lo) / step_deg - 1e-9));
  for (int i = 0; i <= n; ++i) {
    const double deg = i == n ? hi : lo + i * step_deg;
    out.push_back({RawFromDeg(deg), deg});
  }
  return out;
}

absl::StatusOr<std::vector<TrueSensor>> MakeTrueSensors(const RobotSpec& spec,
                                                        const std::vector<JointInterval>& ranges,
                                                        const TrueSensorOptions& options,
                                                        uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (ranges.size() != spec.sensors.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("MakeTrueSensors: %d ranges for %d sensors",
                                                      ranges.size(), spec.sensors.size()));
  }
  std::vector<TrueSensor> out;
  out.reserve(spec.sensors.size());
  for (size_t i = 0; i < spec.sensors.size(); ++i) {
    const SensorSpec& s = spec.sensors[i];
    const JointInterval& r = ranges[i];
    if (!Finite(r.lower_rad) || !Finite(r.upper_rad) || !(r.upper_rad > r.lower_rad)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("MakeTrueSensors: joint \"%s\": range [%g, %g] rad is empty", s.joint,
                          r.lower_rad, r.upper_rad));
    }
    const double lo = r.lower_rad * kRadToDeg;
    const double hi = r.upper_rad * kRadToDeg;
    std::mt19937_64 rng = MakeRng(seed, "sensor.params/" + s.joint);
    // Drawn before any branch so both branches consume the same prefix.
    const double offset_deg = options.table_offset_sigma_deg * Gaussian(rng);
    const double gain = 1.0 + options.table_gain_rel_sigma * Gaussian(rng);
    TrueSensor::Params p;
    if (options.follow_spec_tables && s.manual_calibration.size() >= 2) {
      p = s.kind == SensorKind::kHall ? FitHall(s.manual_calibration, options.hall_linear_fraction)
                                      : FitPotentiometer(s.manual_calibration);
      // The truth is the fitted curve shifted by offset_deg in angle (its
      // zero is not where the jig said) and scaled in gain about its value
      // at the range's middle.
      p.a0_deg += offset_deg;
      const double r_mid = CurveDeg(p, 0.5 * (lo + hi));
      p.c = r_mid + gain * (p.c - r_mid);
      p.a *= gain;
      p.b *= gain;
    } else {
      p = RandomCurve(s.kind, lo, hi, options, rng);
    }
    if (p.kind == SensorKind::kPotentiometer) {
      // Keep the affine form exact: a = 0, a0 at 0 so b is the slope and c
      // the raw at 0 deg.
      p.c = CurveDeg(p, 0.0);
      p.a0_deg = 0;
      p.a = 0;
      p.w_deg = 1;
    }
    p.kind = s.kind;
    FitIntoBand(lo, hi, options.raw_margin_counts, &p);
    out.emplace_back(s.joint, r, p, options.noise_counts, options.spike_probability,
                     options.spike_min_counts, options.spike_max_counts);
  }
  return out;
}

absl::Status SimulateSensorStream(const std::vector<TrueSensor>& sensors,
                                  const Eigen::MatrixXd& angles_rad, uint64_t seed,
                                  Eigen::Matrix<uint16_t, Eigen::Dynamic, Eigen::Dynamic>* raw,
                                  SensorStreamTruth* truth) {
  if (raw == nullptr) return absl::InvalidArgumentError("SimulateSensorStream: raw is null");
  if (angles_rad.rows() != static_cast<Eigen::Index>(sensors.size())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SimulateSensorStream: angles_rad has %d rows for %d sensors",
                        angles_rad.rows(), sensors.size()));
  }
  raw->resize(angles_rad.rows(), angles_rad.cols());
  std::vector<std::pair<int, int>> spikes;
  for (Eigen::Index i = 0; i < angles_rad.rows(); ++i) {
    std::mt19937_64 rng = MakeRng(seed, "sensor.noise/" + sensors[i].joint());
    for (Eigen::Index j = 0; j < angles_rad.cols(); ++j) {
      bool spike = false;
      (*raw)(i, j) = static_cast<uint16_t>(sensors[i].Read(angles_rad(i, j), rng, &spike));
      if (spike) spikes.emplace_back(static_cast<int>(j), static_cast<int>(i));
    }
  }
  if (truth != nullptr) {
    std::sort(spikes.begin(), spikes.end());
    truth->spikes = std::move(spikes);
  }
  return absl::OkStatus();
}

}  // namespace calib::sim
