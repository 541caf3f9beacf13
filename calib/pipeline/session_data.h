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
#include <utility>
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

// Bounding what a long session costs. The engine's fits use a bounded number
// of frames (a few thousand for the alignment, <= 15000 per session for the
// final pass, 6000 pairs per sensor fit), yet a whole session in memory costs
// about 1 MB per second of it (480 Hz x 25 markers, 1 kHz x 24 joints of
// doubles, and the engine's filtered and converted copies of the sensor
// stream), and the time alignment and clock-offset stages are linear in it.
// So of a session longer than max_kept_s only max_kept_s of mocap time is
// kept, as evenly spaced chunks spanning the whole session (so every part of
// the motion is represented), each with every mocap frame in it and the
// sensor samples the engine can read for those frames: at mocap time t the
// engine reads the sensor stream at t + d for clock offsets d in
// [min_offset_s, max_offset_s] (the clock-offset search window, or the given
// offset), plus margin_s for the interpolation's bracketing samples and the
// median prefilter's window. Contiguous chunks rather than an even stride of
// frames: frames strided over 30 min at the final pass's 15000 are 120 ms
// apart, closer than the 200 ms search window, so every sensor sample would
// still be needed.
//
// Example (the server's loader, streaming):
//   SessionWindows w = SessionWindows::Plan(first_frame_s, last_frame_s, {}, frames);
//   if (w.KeepNextFrame(t)) ...;  if (w.KeepSample(sensor_t)) ...;
struct SessionWindowOptions {
  // Mocap time kept per session (s, >= 0; 0 keeps every session whole). A
  // session no longer than this is kept whole. 600 s keeps the 10-minute
  // reference (and anything shorter) whole, so its calibration is exactly
  // that of the whole session, and bounds what a longer one costs. Measured
  // on the built-in hand (bench/job_memory_bench.sh), a job's peak memory is
  // ~170 MB + ~0.5 MB per kept second (with max_frames). A smaller budget is cheaper but
  // worse (engine_bench --keep-s 240 against whole sessions): the worst
  // finger joint 0.252 vs 0.233 deg (seed 7), and the clock-offset estimate
  // on 240 s is unreliable: 0.84 vs 0.24 ms off (seed 7), 1.08 vs 0.37 ms
  // (seed 11, over its 1 ms target), 0.2-2.4 ms for other chunk lengths.
  // Open: choosing the chunks for information (motion).
  double max_kept_s = 600;
  // Length of one chunk (s, > 0): the kept time is split into
  // ceil(max_kept_s / chunk_s) chunks. Long enough that the per-frame pose
  // solves' warm start rarely crosses a gap and the sensor margins (0.2 s a
  // chunk) cost little; short enough for 12 places over the session.
  double chunk_s = 20;
  // The clock offsets (sensor - mocap, s) the engine may read the sensor
  // stream at, min <= max; the defaults are the clock-offset search window
  // (align::ClockOffsetOptions).
  double min_offset_s = -0.100;
  double max_offset_s = 0.100;
  // Extra sensor time kept at each end of a chunk's window (s, >= 0): 10 ms
  // is 10 samples at 1 kHz, above the median window's half (<= 7) plus the
  // bracketing sample.
  double margin_s = 0.010;
  // Mocap frames kept per session (>= 0; 0 keeps every frame the windows
  // keep): of more, an even stride, the smallest that leaves at most this
  // many. The engine's final pass takes an even stride of
  // TrackingOptions::max_fit_frames_per_session frames of each session (the
  // alignment ~1500 of all): with that value here the loader keeps the very
  // frames the final pass would take of a whole session (same stride from
  // frame 0), and the ~19 in 20 frames between them of a 10-minute 480 Hz
  // session (~140 MB with their initial angles) are never stored. Only
  // mocap frames: the sensor samples around them are all kept (frames 42 ms
  // apart and the clock-offset search's 200 ms window need every one).
  int64_t max_frames = 0;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

class SessionWindows {
 public:
  // Every frame and sample kept.
  SessionWindows() = default;
  // The plan for a session whose mocap stream spans [first_s, last_s]
  // (mocap clock) with `frames` frames (0: unknown, no frame stride);
  // options must be valid.
  static SessionWindows Plan(double first_s, double last_s, const SessionWindowOptions& options,
                             int64_t frames = 0);

  // Every frame and sample kept (no chunks, no frame stride).
  bool whole() const { return chunks_.empty() && frame_step_ == 1; }
  // Mocap chunks [begin, end] on the mocap clock, increasing; empty when
  // the whole span is kept.
  const std::vector<std::pair<double, double>>& chunks() const { return chunks_; }
  // Whether the mocap frame at t_s (mocap clock) lies in a chunk (the
  // frame stride aside).
  bool KeepFrame(double t_s) const;
  // Every frame_step()-th frame in the chunks is kept (1: all of them).
  int64_t frame_step() const { return frame_step_; }
  // Whether the session's next mocap frame, at t_s, is kept: in a chunk and
  // on the frame stride. Offer every frame of the session once, in order.
  bool KeepNextFrame(double t_s) {
    if (!KeepFrame(t_s)) return false;
    return in_chunks_++ % frame_step_ == 0;
  }
  // Whether the sensor sample at t_s (sensor clock) is kept.
  bool KeepSample(double t_s) const;

 private:
  std::vector<std::pair<double, double>> chunks_;
  double before_s_ = 0;  // sensor window: [begin + before_s_, end + after_s_]
  double after_s_ = 0;
  int64_t frame_step_ = 1;
  int64_t in_chunks_ = 0;  // frames offered to KeepNextFrame inside the chunks
};

// `s` restricted to the frames and samples `windows` (fresh: no frame
// offered yet) keeps (a copy; all of `s` when whole). The engine benchmark
// uses it to measure what the server's loader does.
SessionData KeepWindows(const SessionData& s, SessionWindows windows);

}  // namespace calib::pipeline

#endif  // CALIB_CALIB_PIPELINE_SESSION_DATA_H_
