// The data behind the report's per-joint plots, computed from the wire
// messages: a joint's manual and new calibration as functions of the raw
// count, and its angle over time from the markers, the manual table and the
// new calibration, thinned for plotting.
//
// Clock convention (calib/align/resample.h, calib/pipeline/calibrate.cc):
// CalibrationResult.clock_offset_s = sensor clock - mocap clock, and the raw
// value belonging to a mocap frame stamped t is the sensor stream read at
// t + offset. So a sensor sample stamped s (sensor clock) sits at mocap time
// s - offset; that is where the manual and new lines are drawn, beside the
// marker estimates (SessionAngles, mocap clock).
//
// Example:
//   absl::StatusOr<fit::FittedCurve> fresh = fit::FittedCurveFromProto(joint_result, "FFJ3");
//   absl::StatusOr<fit::PiecewiseLinearCalibration> manual = ManualTable(sensor);
//   TimeSeriesOptions options{.clock_offset_s = result.clock_offset_s, .buckets = 480};
//   absl::StatusOr<SessionTimeSeries> series =
//       JointTimeSeriesFor(result.angles(0), sensors, calibrations, options);
#ifndef CALIB_CLIENT_REPORT_JOINT_SERIES_H_
#define CALIB_CLIENT_REPORT_JOINT_SERIES_H_

#include <map>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "calib/fit/curve_proto.h"
#include "calib/fit/manual_calibration.h"
#include "calib/v1/calibration.pb.h"
#include "calib/v1/robot.pb.h"
#include "formats/csv.h"
#include "client/report/svg_plot.h"

namespace calib::report {

// The robot's manual (jig) table of `sensor`, evaluated by Shadow's rule;
// INVALID_ARGUMENT naming the joint and the rule a bad table breaks.
absl::StatusOr<fit::PiecewiseLinearCalibration> ManualTable(const calib::v1::JointSensor& sensor);

// One joint's two calibrations; either may be missing (e.g. a kept-manual
// joint has no new one, a robot without a valid table no manual one).
struct JointCalibrations {
  std::optional<fit::PiecewiseLinearCalibration> manual;
  std::optional<fit::FittedCurve> fresh;
};

struct TimeSeriesOptions {
  // Sensor clock - mocap clock, seconds.
  double clock_offset_s = 0;
  // Horizontal bins of the plot (about its width in px); each line keeps at
  // most 2 points per bin (DownsampleMinMax).
  int buckets = 480;
  // A step between consecutive samples longer than this many times the
  // stream's median step is a gap in the recording: the line breaks there.
  double gap_factor = 20;
};

// One joint over time, seconds since `t0_s` on the mocap clock, degrees.
struct JointTimeSeries {
  XySeries estimate;  // marker-based estimate (SessionAngles)
  XySeries manual;    // the manual table applied to the raw samples
  XySeries fresh;     // the new calibration applied to the raw samples
};

struct SessionTimeSeries {
  // Mocap time of x = 0: the first frame with angles (else the first sensor
  // sample, moved onto the mocap clock).
  double t0_s = 0;
  // End of the plotted span, seconds since t0_s.
  double span_s = 0;
  std::map<std::string, JointTimeSeries> joints;
};

// The series of every joint in `calibrations` over the session. The raw
// samples get the pipeline's 3-sample running median first (it removes
// single-sample ADC spikes the calibration never saw), are thinned, and then
// mapped through each calibration (exact bin extremes for monotonic ones). Joints missing from
// `angles` or `sensors` get empty series. INVALID_ARGUMENT when the sizes
// disagree (angles_deg must be frames x joints, raw samples x joints).
absl::StatusOr<SessionTimeSeries> JointTimeSeriesFor(
    const calib::v1::SessionAngles& angles, const formats::SensorTable& sensors,
    const std::map<std::string, JointCalibrations>& calibrations, const TimeSeriesOptions& options);

}  // namespace calib::report

#endif  // CALIB_CLIENT_REPORT_JOINT_SERIES_H_
