#include "formats/batching.h"

#include <algorithm>
#include <limits>

#include "absl/strings/str_cat.h"

namespace calib::formats {
namespace {

// Limits per batch besides the mocap frame count (see the header contract).
constexpr int64_t kSensorSamplesPerMocapFrame = 4;
constexpr int64_t kTargetBatchBytes = 4 << 20;

int64_t CeilDiv(int64_t a, int64_t b) { return (a + b - 1) / b; }

// Row range of batch `seq` when `count` rows are spread over `batches`.
RowRange SpreadRange(int64_t seq, int64_t count, int64_t batches) {
  // count * batches stays far below 2^63 for any realistic session.
  return RowRange{seq * count / batches, (seq + 1) * count / batches};
}

}  // namespace

SampleBatcher::SampleBatcher(const MocapTable* mocap, const SensorTable* sensors,
                             int64_t mocap_frames_per_batch)
    : mocap_(mocap), sensors_(sensors) {
  const int64_t per_batch = std::max<int64_t>(1, mocap_frames_per_batch);
  const int64_t frames = mocap_frames();
  const int64_t samples = sensor_samples();
  if (frames + samples == 0) return;
  // Encoded size estimate: timestamp + 3 floats and a bool per marker per
  // frame; timestamp + a float per joint per sample.
  const int64_t bytes = frames * (8 + (mocap_ ? mocap_->markers() : 0) * 13) +
                        samples * (8 + (sensors_ ? sensors_->joint_count() : 0) * 4);
  num_batches_ = std::max({int64_t{1}, CeilDiv(frames, per_batch),
                           CeilDiv(samples, per_batch * kSensorSamplesPerMocapFrame),
                           CeilDiv(bytes, kTargetBatchBytes)});
}

RowRange SampleBatcher::MocapRange(int64_t seq) const {
  return SpreadRange(seq, mocap_frames(), num_batches_);
}

RowRange SampleBatcher::SensorRange(int64_t seq) const {
  return SpreadRange(seq, sensor_samples(), num_batches_);
}

calib::v1::SampleBatch SampleBatcher::Batch(int64_t seq) const {
  calib::v1::SampleBatch batch;
  batch.set_seq(seq);
  if (RowRange rows = MocapRange(seq); rows.size() > 0) {
    const int64_t markers = mocap_->markers();
    calib::v1::MocapBlock* block = batch.mutable_mocap();
    block->mutable_marker_ids()->Add(mocap_->marker_ids.begin(), mocap_->marker_ids.end());
    block->mutable_timestamps_s()->Add(mocap_->timestamps_s.begin() + rows.begin,
                                       mocap_->timestamps_s.begin() + rows.end);
    block->mutable_positions_m()->Add(mocap_->positions_m.begin() + rows.begin * markers * 3,
                                      mocap_->positions_m.begin() + rows.end * markers * 3);
    block->mutable_visible()->Reserve(rows.size() * markers);
    for (int64_t i = rows.begin * markers; i < rows.end * markers; ++i) {
      block->add_visible(mocap_->visible[i] != 0);
    }
  }
  if (RowRange rows = SensorRange(seq); rows.size() > 0) {
    const int64_t joints = sensors_->joint_count();
    calib::v1::SensorBlock* block = batch.mutable_sensors();
    block->mutable_joints()->Add(sensors_->joints.begin(), sensors_->joints.end());
    block->mutable_timestamps_s()->Add(sensors_->timestamps_s.begin() + rows.begin,
                                       sensors_->timestamps_s.begin() + rows.end);
    block->mutable_raw()->Add(sensors_->raw.begin() + rows.begin * joints,
                              sensors_->raw.begin() + rows.end * joints);
  }
  return batch;
}

int64_t SampleCollector::MarkerColumn(const std::string& id) {
  auto [it, inserted] = marker_columns_.emplace(id, mocap_.markers());
  if (!inserted) return it->second;
  // A new marker: widen the earlier frames, where it was not visible. Rare
  // (the uploader sends the same ids in every batch), so rebuilding is fine.
  const int64_t old_markers = mocap_.markers();
  const int64_t frames = mocap_.frames();
  std::vector<float> positions(frames * (old_markers + 1) * 3, 0.0f);
  std::vector<uint8_t> visible(frames * (old_markers + 1), 0);
  for (int64_t frame = 0; frame < frames; ++frame) {
    std::copy_n(mocap_.positions_m.begin() + frame * old_markers * 3, old_markers * 3,
                positions.begin() + frame * (old_markers + 1) * 3);
    std::copy_n(mocap_.visible.begin() + frame * old_markers, old_markers,
                visible.begin() + frame * (old_markers + 1));
  }
  mocap_.positions_m = std::move(positions);
  mocap_.visible = std::move(visible);
  mocap_.marker_ids.push_back(id);
  return it->second;
}

int64_t SampleCollector::JointColumn(const std::string& joint) {
  auto [it, inserted] = joint_columns_.emplace(joint, sensors_.joint_count());
  if (!inserted) return it->second;
  const int64_t old_joints = sensors_.joint_count();
  const int64_t samples = sensors_.samples();
  std::vector<float> raw(samples * (old_joints + 1), std::numeric_limits<float>::quiet_NaN());
  for (int64_t sample = 0; sample < samples; ++sample) {
    std::copy_n(sensors_.raw.begin() + sample * old_joints, old_joints,
                raw.begin() + sample * (old_joints + 1));
  }
  sensors_.raw = std::move(raw);
  sensors_.joints.push_back(joint);
  return it->second;
}

absl::Status SampleCollector::Add(const calib::v1::SampleBatch& batch) {
  // Check the block shapes first, so a bad batch changes nothing.
  const calib::v1::MocapBlock& mocap = batch.mocap();
  const int64_t frames = mocap.timestamps_s_size();
  const int64_t markers = mocap.marker_ids_size();
  if (mocap.positions_m_size() != frames * markers * 3 ||
      mocap.visible_size() != frames * markers) {
    return absl::DataLossError(absl::StrCat(
        "batch ", batch.seq(), ": mocap block has ", frames, " frames x ", markers, " markers but ",
        mocap.positions_m_size(), " positions and ", mocap.visible_size(), " visibility flags"));
  }
  const calib::v1::SensorBlock& sensors = batch.sensors();
  const int64_t samples = sensors.timestamps_s_size();
  const int64_t joints = sensors.joints_size();
  if (sensors.raw_size() != samples * joints) {
    return absl::DataLossError(absl::StrCat("batch ", batch.seq(), ": sensor block has ", samples,
                                            " samples x ", joints, " joints but ",
                                            sensors.raw_size(), " raw values"));
  }

  // Mocap: map the batch's columns onto the table's, then append its frames.
  if (frames > 0) {
    std::vector<int64_t> columns(markers);
    for (int64_t m = 0; m < markers; ++m) columns[m] = MarkerColumn(mocap.marker_ids(m));
    const int64_t width = mocap_.markers();
    const int64_t first = mocap_.frames();
    mocap_.timestamps_s.insert(mocap_.timestamps_s.end(), mocap.timestamps_s().begin(),
                               mocap.timestamps_s().end());
    mocap_.positions_m.resize((first + frames) * width * 3, 0.0f);
    mocap_.visible.resize((first + frames) * width, 0);
    for (int64_t f = 0; f < frames; ++f) {
      for (int64_t m = 0; m < markers; ++m) {
        const int64_t cell = (first + f) * width + columns[m];
        if (!mocap.visible(f * markers + m)) continue;
        mocap_.visible[cell] = 1;
        for (int axis = 0; axis < 3; ++axis) {
          mocap_.positions_m[cell * 3 + axis] = mocap.positions_m((f * markers + m) * 3 + axis);
        }
      }
    }
  }

  // Sensors: same, with NaN for joints the batch does not carry.
  if (samples > 0) {
    std::vector<int64_t> columns(joints);
    for (int64_t j = 0; j < joints; ++j) columns[j] = JointColumn(sensors.joints(j));
    const int64_t width = sensors_.joint_count();
    const int64_t first = sensors_.samples();
    sensors_.timestamps_s.insert(sensors_.timestamps_s.end(), sensors.timestamps_s().begin(),
                                 sensors.timestamps_s().end());
    sensors_.raw.resize((first + samples) * width, std::numeric_limits<float>::quiet_NaN());
    for (int64_t s = 0; s < samples; ++s) {
      for (int64_t j = 0; j < joints; ++j) {
        sensors_.raw[(first + s) * width + columns[j]] = sensors.raw(s * joints + j);
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace calib::formats
