#include "calib/sim/jig.h"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "absl/strings/str_format.h"
#include "calib/sim/rng.h"

namespace calib::sim {
namespace {

constexpr double kRadToDeg = 180.0 / M_PI;
constexpr double kDegToRad = M_PI / 180.0;
constexpr int kMaxRedraws = 100;
constexpr double kMinSeparationShare = 0.1;

absl::Status Bad(const char* field, double value, const char* rule) {
  return absl::InvalidArgumentError(absl::StrFormat("JigOptions.%s = %g: %s", field, value, rule));
}

bool IsThumbJoint(const std::string& joint) {
  return joint.size() >= 2 && std::toupper(static_cast<unsigned char>(joint[0])) == 'T' &&
         std::toupper(static_cast<unsigned char>(joint[1])) == 'H';
}

std::vector<double> GridPoints(double lo, double hi, double step) {
  std::vector<double> out;
  const double eps = 1e-9;
  for (int k = static_cast<int>(std::ceil(lo / step - eps)); k * step <= hi + eps; ++k) {
    out.push_back(k * step);
  }
  return out;
}

// Keeps n of the points, evenly spread, always the two ends.
std::vector<double> Thin(const std::vector<double>& pts, int n) {
  if (static_cast<int>(pts.size()) <= n) return pts;
  std::vector<double> out;
  const int m = static_cast<int>(pts.size());
  for (int i = 0; i < n; ++i) {
    out.push_back(pts[static_cast<int>(std::lround(static_cast<double>(i) * (m - 1) / (n - 1)))]);
  }
  return out;
}

}  // namespace

absl::Status JigOptions::Validate() const {
  if (!std::isfinite(finger_placement_sigma_deg) || finger_placement_sigma_deg < 0 ||
      finger_placement_sigma_deg > 20)
    return Bad("finger_placement_sigma_deg", finger_placement_sigma_deg, "must be in [0, 20]");
  if (!std::isfinite(thumb_placement_sigma_deg) || thumb_placement_sigma_deg < 0 ||
      thumb_placement_sigma_deg > 20)
    return Bad("thumb_placement_sigma_deg", thumb_placement_sigma_deg, "must be in [0, 20]");
  if (steps_deg.empty()) return Bad("steps_deg.size()", 0, "must list at least one step");
  for (double s : steps_deg) {
    if (!std::isfinite(s) || s <= 0) return Bad("steps_deg[]", s, "must be > 0");
  }
  if (min_points < 2) return Bad("min_points", min_points, "must be >= 2");
  if (preferred_points < min_points)
    return Bad("preferred_points", preferred_points, "must be >= min_points");
  if (max_points < preferred_points)
    return Bad("max_points", max_points, "must be >= preferred_points");
  if (samples_per_point < 1) return Bad("samples_per_point", samples_per_point, "must be >= 1");
  return absl::OkStatus();
}

std::vector<double> JigAnglesDeg(const JointInterval& range, const JigOptions& options) {
  const double lo = range.lower_rad * kRadToDeg;
  const double hi = range.upper_rad * kRadToDeg;
  std::vector<double> most;
  for (double step : options.steps_deg) {
    std::vector<double> pts = GridPoints(lo, hi, step);
    if (static_cast<int>(pts.size()) >= options.preferred_points) {
      return Thin(pts, options.max_points);
    }
    if (pts.size() > most.size()) most = std::move(pts);
  }
  if (static_cast<int>(most.size()) < options.min_points) {
    // A range too small for every grid: its ends and middle.
    most.clear();
    for (int i = 0; i < options.min_points; ++i) {
      most.push_back(lo + (hi - lo) * i / (options.min_points - 1));
    }
  }
  return Thin(most, options.max_points);
}

absl::StatusOr<std::vector<JigCalibration>> SimulateJigCalibration(
    const std::vector<TrueSensor>& sensors, const JigOptions& options, uint64_t seed) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<JigCalibration> out;
  out.reserve(sensors.size());
  for (const TrueSensor& sensor : sensors) {
    std::mt19937_64 rng = MakeRng(seed, "jig/" + sensor.joint());
    const JointInterval& range = sensor.range();
    const double lo = range.lower_rad * kRadToDeg;
    const double hi = range.upper_rad * kRadToDeg;
    const std::vector<double> nominal = JigAnglesDeg(range, options);
    const int n = static_cast<int>(nominal.size());
    const double sigma = IsThumbJoint(sensor.joint()) ? options.thumb_placement_sigma_deg
                                                      : options.finger_placement_sigma_deg;
    // Smallest gap between nominal points. A draw whose true angles come
    // closer than a tenth of it, or whose raw readings are not strictly
    // monotonic, is redrawn (a technician would notice a reversed pair and
    // redo it). The share is small so the redraws barely trim the error
    // distribution (about 1% low in RMS on the thumb's 22.5 deg grid).
    double gap = hi - lo;
    for (int i = 1; i < n; ++i) gap = std::min(gap, nominal[i] - nominal[i - 1]);
    std::vector<double> truth(n), raws(n);
    double shrink = 1.0;
    for (int attempt = 0;; ++attempt) {
      if (attempt >= kMaxRedraws) shrink *= 0.5;
      for (int i = 0; i < n; ++i) {
        double t = nominal[i] + shrink * sigma * Gaussian(rng);
        if (options.clamp_to_range) t = std::clamp(t, lo, hi);
        truth[i] = t;
      }
      for (int i = 0; i < n; ++i) {
        double sum = 0;
        for (int k = 0; k < options.samples_per_point; ++k) {
          // Through the true sensor with its noise; a spike is retaken.
          bool spike = true;
          int raw = 0;
          for (int tries = 0; spike && tries < 16; ++tries) {
            raw = sensor.Read(truth[i] * kDegToRad, rng, &spike);
          }
          sum += raw;
        }
        raws[i] = std::round(sum / options.samples_per_point);
      }
      bool ok = true;
      const double dir = raws[n - 1] > raws[0] ? 1.0 : -1.0;
      for (int i = 1; i < n; ++i) {
        ok = ok && truth[i] - truth[i - 1] >= kMinSeparationShare * gap &&
             dir * (raws[i] - raws[i - 1]) > 0;
      }
      if (ok || shrink < 1e-6) break;
    }
    JigCalibration jig;
    jig.joint = sensor.joint();
    for (int i = 0; i < n; ++i) {
      jig.table.push_back({raws[i], nominal[i]});
      jig.true_angle_deg.push_back(truth[i]);
      jig.error_deg.push_back(nominal[i] - sensor.AngleFromRaw(raws[i]) * kRadToDeg);
    }
    out.push_back(std::move(jig));
  }
  return out;
}

absl::Status ApplyJigCalibration(const std::vector<JigCalibration>& jig, RobotSpec* spec) {
  if (spec == nullptr) return absl::InvalidArgumentError("ApplyJigCalibration: spec is null");
  for (const JigCalibration& j : jig) {
    const int k = spec->SensorIndex(j.joint);
    if (k < 0) {
      return absl::NotFoundError(
          absl::StrFormat("ApplyJigCalibration: the robot has no sensor on joint \"%s\"", j.joint));
    }
    spec->sensors[k].manual_calibration = j.table;
  }
  return absl::OkStatus();
}

}  // namespace calib::sim
