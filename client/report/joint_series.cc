#include "client/report/joint_series.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace calib::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The median step of non-decreasing timestamps (0 when fewer than 2).
double MedianStep(const std::vector<double>& t) {
  std::vector<double> steps;
  for (size_t i = 1; i < t.size(); ++i) steps.push_back(t[i] - t[i - 1]);
  if (steps.empty()) return 0;
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  return steps[steps.size() / 2];
}

// Appends (x, y) to a series, with a NaN point first when x lies more than
// `max_step` after the previous point (a recording gap breaks the line).
void Append(XySeries& s, double x, double y, double max_step) {
  if (!s.x.empty() && max_step > 0 && x - s.x.back() > max_step) {
    s.x.push_back(s.x.back());
    s.y.push_back(kNaN);
  }
  s.x.push_back(x);
  s.y.push_back(y);
}

XySeries Thin(const XySeries& s, double span_s, int buckets) {
  return DownsampleMinMax(s.x, s.y, 0, span_s, buckets);
}

int ColumnOf(const google::protobuf::RepeatedPtrField<std::string>& names,
             const std::string& name) {
  for (int i = 0; i < names.size(); ++i) {
    if (names[i] == name) return i;
  }
  return -1;
}

int ColumnOf(const std::vector<std::string>& names, const std::string& name) {
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace

absl::StatusOr<fit::PiecewiseLinearCalibration> ManualTable(const calib::v1::JointSensor& sensor) {
  std::vector<CalibrationPoint> table;
  for (const calib::v1::CalibrationPoint& p : sensor.manual_calibration()) {
    table.push_back({p.raw(), p.angle_deg()});
  }
  absl::StatusOr<fit::PiecewiseLinearCalibration> manual =
      fit::PiecewiseLinearCalibration::Create(std::move(table));
  if (!manual.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("joint ", sensor.joint(), ": manual table: ", manual.status().message()));
  }
  return manual;
}

absl::StatusOr<SessionTimeSeries> JointTimeSeriesFor(
    const calib::v1::SessionAngles& angles, const formats::SensorTable& sensors,
    const std::map<std::string, JointCalibrations>& calibrations,
    const TimeSeriesOptions& options) {
  const size_t frames = static_cast<size_t>(angles.timestamps_s_size());
  const size_t angle_joints = static_cast<size_t>(angles.joints_size());
  if (static_cast<size_t>(angles.angles_deg_size()) != frames * angle_joints) {
    return absl::InvalidArgumentError(
        absl::StrFormat("angles of %s: %d values for %d frames x %d joints", angles.session(),
                        angles.angles_deg_size(), frames, angle_joints));
  }
  const size_t samples = sensors.timestamps_s.size();
  const size_t sensor_joints = sensors.joints.size();
  if (sensors.raw.size() != samples * sensor_joints) {
    return absl::InvalidArgumentError(
        absl::StrFormat("sensor samples: %d raw values for %d samples x %d joints",
                        sensors.raw.size(), samples, sensor_joints));
  }

  SessionTimeSeries out;
  // Sensor sample times on the mocap clock.
  std::vector<double> sensor_t(samples);
  for (size_t i = 0; i < samples; ++i) {
    sensor_t[i] = sensors.timestamps_s[i] - options.clock_offset_s;
  }
  const std::vector<double> frame_t(angles.timestamps_s().begin(), angles.timestamps_s().end());
  double t_end = -std::numeric_limits<double>::infinity();
  if (!frame_t.empty()) {
    out.t0_s = frame_t.front();
    t_end = frame_t.back();
  } else if (!sensor_t.empty()) {
    out.t0_s = sensor_t.front();
  }
  if (!sensor_t.empty()) t_end = std::max(t_end, sensor_t.back());
  out.span_s = std::isfinite(t_end) ? std::max(0.0, t_end - out.t0_s) : 0;
  const double frame_gap = options.gap_factor * MedianStep(frame_t);
  const double sensor_gap = options.gap_factor * MedianStep(sensor_t);

  std::vector<double> raw(samples);
  for (const auto& [joint, calibration] : calibrations) {
    JointTimeSeries series;
    if (const int a = ColumnOf(angles.joints(), joint); a >= 0) {
      XySeries estimate;
      for (size_t f = 0; f < frames; ++f) {
        Append(estimate, frame_t[f] - out.t0_s, angles.angles_deg(f * angle_joints + a), frame_gap);
      }
      series.estimate = Thin(estimate, out.span_s, options.buckets);
    }
    const int c = ColumnOf(sensors.joints, joint);
    if (c >= 0 && (calibration.manual || calibration.fresh)) {
      for (size_t i = 0; i < samples; ++i) raw[i] = sensors.raw[i * sensor_joints + c];
      // The pipeline's 3-sample running median (ends kept as they are).
      std::vector<double> filtered = raw;
      for (size_t i = 1; i + 1 < samples; ++i) {
        double w[3] = {raw[i - 1], raw[i], raw[i + 1]};
        if (!std::isfinite(w[0]) || !std::isfinite(w[1]) || !std::isfinite(w[2])) continue;
        std::sort(w, w + 3);
        filtered[i] = w[1];
      }
      // Thinned on the raw value, then mapped: for a monotonic calibration
      // the bins' extremes of raw are those of the angle.
      XySeries raw_series;
      raw_series.x.reserve(samples);
      raw_series.y.reserve(samples);
      for (size_t i = 0; i < samples; ++i) {
        Append(raw_series, sensor_t[i] - out.t0_s, filtered[i], sensor_gap);
      }
      const XySeries thin = Thin(raw_series, out.span_s, options.buckets);
      auto map = [&thin](auto&& angle_deg) {
        XySeries s{thin.x, {}};
        s.y.reserve(thin.y.size());
        for (double r : thin.y) s.y.push_back(std::isfinite(r) ? angle_deg(r) : kNaN);
        return s;
      };
      if (calibration.manual) {
        series.manual = map([&](double r) { return calibration.manual->AngleDegFromRaw(r); });
      }
      if (calibration.fresh) {
        series.fresh = map([&](double r) { return calibration.fresh->AngleDegFromRaw(r); });
      }
    }
    out.joints.emplace(joint, std::move(series));
  }
  return out;
}

}  // namespace calib::report
