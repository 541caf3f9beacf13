#include "calib/pipeline/session_data.h"

#include <algorithm>
#include <cmath>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_format.h"

namespace calib::pipeline {
namespace {

absl::Status CheckTimes(const std::string& id, const std::vector<double>& t, const char* field) {
  for (size_t i = 0; i < t.size(); ++i) {
    if (!std::isfinite(t[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: %s[%d] is not finite", id, field, i));
    }
    if (i > 0 && t[i] < t[i - 1]) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: %s[%d] = %.6f goes backwards (previous %.6f)", id, field, i,
                          t[i], t[i - 1]));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckNames(const std::string& id, const std::vector<std::string>& names,
                        const char* field) {
  absl::flat_hash_set<std::string> seen;
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i].empty()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: %s[%d] is empty", id, field, i));
    }
    if (!seen.insert(names[i]).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: %s[%d] \"%s\" appears twice", id, field, i, names[i]));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status SessionData::Validate() const {
  if (absl::Status s = CheckNames(id, marker_ids, "marker_ids"); !s.ok()) return s;
  if (absl::Status s = CheckNames(id, joints, "joints"); !s.ok()) return s;
  if (absl::Status s = CheckTimes(id, mocap_timestamps_s, "mocap_timestamps_s"); !s.ok()) return s;
  if (absl::Status s = CheckTimes(id, sensor_timestamps_s, "sensor_timestamps_s"); !s.ok()) {
    return s;
  }
  const size_t cells = mocap_timestamps_s.size() * marker_ids.size();
  if (positions_m.size() != 3 * cells) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "session %s: positions_m has %d values, expected 3 x %d frames x %d markers", id,
        positions_m.size(), mocap_timestamps_s.size(), marker_ids.size()));
  }
  if (visible.size() != cells) {
    return absl::InvalidArgumentError(
        absl::StrFormat("session %s: visible has %d values, expected %d frames x %d markers", id,
                        visible.size(), mocap_timestamps_s.size(), marker_ids.size()));
  }
  if (raw.size() != sensor_timestamps_s.size() * joints.size()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("session %s: raw has %d values, expected %d samples x %d joints", id,
                        raw.size(), sensor_timestamps_s.size(), joints.size()));
  }
  for (size_t i = 0; i < positions_m.size(); ++i) {
    if (visible[i / 3] && !std::isfinite(positions_m[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: positions_m of frame %d marker \"%s\" is not finite", id,
                          i / 3 / marker_ids.size(), marker_ids[(i / 3) % marker_ids.size()]));
    }
  }
  for (size_t i = 0; i < raw.size(); ++i) {
    if (!std::isfinite(raw[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("session %s: raw of sample %d joint \"%s\" is not finite", id,
                          i / joints.size(), joints[i % joints.size()]));
    }
  }
  if (kind == SessionKind::kLoopClosure && loop_fingertips.size() != 2) {
    return absl::InvalidArgumentError(
        absl::StrFormat("session %s: a loop-closure session names 2 loop_fingertips, got %d", id,
                        loop_fingertips.size()));
  }
  return absl::OkStatus();
}

absl::Status SessionWindowOptions::Validate() const {
  auto bad = [](const char* field, double value, const char* rule) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SessionWindowOptions.%s = %g: %s", field, value, rule));
  };
  if (!(max_kept_s >= 0) || !std::isfinite(max_kept_s))
    return bad("max_kept_s", max_kept_s, "must be finite and >= 0");
  if (!(chunk_s > 0) || !std::isfinite(chunk_s)) return bad("chunk_s", chunk_s, "must be > 0");
  if (!std::isfinite(min_offset_s)) return bad("min_offset_s", min_offset_s, "must be finite");
  if (!std::isfinite(max_offset_s) || max_offset_s < min_offset_s)
    return bad("max_offset_s", max_offset_s, "must be finite and >= min_offset_s");
  if (!(margin_s >= 0) || !std::isfinite(margin_s))
    return bad("margin_s", margin_s, "must be finite and >= 0");
  if (max_frames < 0) return bad("max_frames", static_cast<double>(max_frames), "must be >= 0");
  return absl::OkStatus();
}

SessionWindows SessionWindows::Plan(double first_s, double last_s,
                                    const SessionWindowOptions& options, int64_t frames) {
  SessionWindows w;
  const double span_s = last_s - first_s;
  // The frames the chunks keep: all, or their share of the span, rounded up
  // with one per chunk for its ends (an overestimate only makes the stride
  // coarser by one, never leaves more than max_frames).
  auto set_step = [&](int64_t in_chunks) {
    if (options.max_frames > 0 && in_chunks > options.max_frames) {
      w.frame_step_ = (in_chunks + options.max_frames - 1) / options.max_frames;
    }
  };
  if (options.max_kept_s == 0 || !(span_s > options.max_kept_s)) {
    set_step(frames);
    return w;
  }
  // Chunks centred in equal slots of the span: the first and last slots'
  // halves outside their chunks are what an even spread leaves at the ends.
  const int n = static_cast<int>(std::ceil(options.max_kept_s / options.chunk_s - 1e-9));
  const double slot_s = span_s / n;
  const double length_s = options.max_kept_s / n;
  for (int i = 0; i < n; ++i) {
    const double begin_s = first_s + i * slot_s + 0.5 * (slot_s - length_s);
    w.chunks_.emplace_back(begin_s, begin_s + length_s);
  }
  w.before_s_ = options.min_offset_s - options.margin_s;
  w.after_s_ = options.max_offset_s + options.margin_s;
  set_step(static_cast<int64_t>(std::ceil(frames * (options.max_kept_s / span_s))) + n);
  return w;
}

bool SessionWindows::KeepFrame(double t_s) const {
  if (chunks_.empty()) return true;
  // The last chunk beginning at or before t.
  auto it = std::upper_bound(chunks_.begin(), chunks_.end(), t_s,
                             [](double t, const auto& c) { return t < c.first; });
  return it != chunks_.begin() && t_s <= std::prev(it)->second;
}

bool SessionWindows::KeepSample(double t_s) const {
  if (chunks_.empty()) return true;
  // Every chunk's sensor window is widened alike, so windows ordered by
  // begin are ordered by end too: if the last one beginning at or before t
  // ends before t, so do all earlier ones.
  auto it = std::upper_bound(chunks_.begin(), chunks_.end(), t_s,
                             [&](double t, const auto& c) { return t < c.first + before_s_; });
  return it != chunks_.begin() && t_s <= std::prev(it)->second + after_s_;
}

SessionData KeepWindows(const SessionData& s, SessionWindows windows) {
  if (windows.whole()) return s;
  SessionData out;
  out.id = s.id;
  out.kind = s.kind;
  out.loop_fingertips = s.loop_fingertips;
  out.marker_ids = s.marker_ids;
  out.joints = s.joints;
  const size_t markers = s.marker_ids.size(), joints = s.joints.size();
  for (size_t f = 0; f < s.mocap_timestamps_s.size(); ++f) {
    if (!windows.KeepNextFrame(s.mocap_timestamps_s[f])) continue;
    out.mocap_timestamps_s.push_back(s.mocap_timestamps_s[f]);
    out.positions_m.insert(out.positions_m.end(), s.positions_m.begin() + 3 * f * markers,
                           s.positions_m.begin() + 3 * (f + 1) * markers);
    out.visible.insert(out.visible.end(), s.visible.begin() + f * markers,
                       s.visible.begin() + (f + 1) * markers);
  }
  for (size_t i = 0; i < s.sensor_timestamps_s.size(); ++i) {
    if (!windows.KeepSample(s.sensor_timestamps_s[i])) continue;
    out.sensor_timestamps_s.push_back(s.sensor_timestamps_s[i]);
    out.raw.insert(out.raw.end(), s.raw.begin() + i * joints, s.raw.begin() + (i + 1) * joints);
  }
  return out;
}

}  // namespace calib::pipeline
