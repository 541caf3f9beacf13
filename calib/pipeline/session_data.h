// SessionData: one recorded session as the engine consumes it, in memory.
//
// Purpose: the calibration pipeline runs on sessions the server read from
// storage (or a test took from the simulator); this is the one in-memory form
// they share, in the upload's column layout and SI units (metres, seconds,
// raw ADC counts), each stream on its own clock.
//
// Contract (Validate): timestamps finite and non-decreasing; positions_m has
// 3 values per (frame, marker) and visible one per (frame, marker); raw one per
// (sample, joint); ids unique and non-empty. Marker and joint order is the
// session's own; the pipeline matches them to the robot config by name.
//
// Example:
//   SessionData s;
//   s.kind = SessionKind::kTracking;
//   s.marker_ids = {"ff_ext", ...};
//   s.mocap_timestamps_s = ...;  s.positions_m = ...;  s.visible = ...;
//   s.joints = {"FFJ1", ...};    s.sensor_timestamps_s = ...;  s.raw = ...;
//   if (absl::Status st = s.Validate(); !st.ok()) return st;
#ifndef CALIB_CALIB_PIPELINE_SESSION_DATA_H_
#define CALIB_CALIB_PIPELINE_SESSION_DATA_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace calib::pipeline {

enum class SessionKind { kTracking, kLoopClosure };

struct SessionData {
  std::string id;  // labels messages, e.g. "robots/h1/sessions/tracking-1"
  SessionKind kind = SessionKind::kTracking;
  // LOOP_CLOSURE only: the two fingertips held together (robot config
  // fingertip names), thumb first, e.g. {"th", "ff"}.
  std::vector<std::string> loop_fingertips;

  // Mocap stream (mocap clock): positions_m is [frame][marker][xyz] in the
  // mocap system's frame; visible is [frame][marker], 1 = reported.
  std::vector<std::string> marker_ids;
  std::vector<double> mocap_timestamps_s;
  std::vector<float> positions_m;
  std::vector<uint8_t> visible;

  // Sensor stream (sensor clock): raw is [sample][joint], ADC counts.
  std::vector<std::string> joints;
  std::vector<double> sensor_timestamps_s;
  std::vector<double> raw;

  int64_t num_frames() const { return static_cast<int64_t>(mocap_timestamps_s.size()); }
  int64_t num_samples() const { return static_cast<int64_t>(sensor_timestamps_s.size()); }
  int num_markers() const { return static_cast<int>(marker_ids.size()); }
  int num_joints() const { return static_cast<int>(joints.size()); }

  // OK, or INVALID_ARGUMENT naming the session id, the field and the index.
  absl::Status Validate() const;
};

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_SESSION_DATA_H_
