#include "calib/pipeline/session_data.h"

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

}  // namespace calib::pipeline
