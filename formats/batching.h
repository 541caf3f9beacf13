// Splitting sample tables into calib.v1.SampleBatch messages for upload, and
// joining downloaded batches back into tables.
//
// Batching contract (SampleBatcher):
//   - The number of batches B is the smallest that keeps every batch within
//     `mocap_frames_per_batch` mocap frames, 4 x that many sensor samples, and
//     about 4 MiB of encoded data (well below the server's 16 MiB limit).
//   - Batch i holds mocap frames [floor(i*F/B), floor((i+1)*F/B)) and sensor
//     samples [floor(i*S/B), floor((i+1)*S/B)) for F frames and S samples, so
//     both streams are spread evenly and end in the last batch together.
//   - It depends only on the tables and the batch size: uploading the same
//     files with the same batch size again gives identical batches, which is
//     what makes resuming (and duplicate detection on the server) work.
//   - A batch whose range of a stream is empty leaves that block unset.
//
// Example:
//   SampleBatcher batcher(&mocap, &sensors, /*mocap_frames_per_batch=*/1024);
//   for (int64_t seq = 0; seq < batcher.num_batches(); ++seq) {
//     calib::v1::SampleBatch batch = batcher.Batch(seq);
//     ...
//   }
#ifndef CALIB_FORMATS_BATCHING_H_
#define CALIB_FORMATS_BATCHING_H_

#include <cstdint>
#include <map>
#include <string>

#include "absl/status/status.h"
#include "calib/v1/session.pb.h"
#include "formats/csv.h"

namespace calib::formats {

// Default mocap frames per batch (about 1 s at 1 kHz; ~330 KB for 25 markers).
inline constexpr int64_t kDefaultMocapFramesPerBatch = 1024;

// A half-open range [begin, end) of rows of a table.
struct RowRange {
  int64_t begin = 0;
  int64_t end = 0;
  int64_t size() const { return end - begin; }
};

// Deterministic split of a mocap and a sensor table into batches. Both tables
// are borrowed and must outlive the batcher; either may be null (that stream
// is not uploaded).
class SampleBatcher {
 public:
  SampleBatcher(const MocapTable* mocap, const SensorTable* sensors,
                int64_t mocap_frames_per_batch = kDefaultMocapFramesPerBatch);

  int64_t num_batches() const { return num_batches_; }
  int64_t mocap_frames() const { return mocap_ ? mocap_->frames() : 0; }
  int64_t sensor_samples() const { return sensors_ ? sensors_->samples() : 0; }

  // The rows of each table that batch `seq` (0 <= seq < num_batches()) holds.
  RowRange MocapRange(int64_t seq) const;
  RowRange SensorRange(int64_t seq) const;

  // Builds batch `seq`, with SampleBatch.seq = seq.
  calib::v1::SampleBatch Batch(int64_t seq) const;

 private:
  const MocapTable* mocap_;
  const SensorTable* sensors_;
  int64_t num_batches_ = 0;
};

// Joins batches (as ReadSamples streams them) into one mocap and one sensor
// table. Marker and joint columns are the union over all batches in order of
// first appearance; a marker absent from a batch is not visible in its frames,
// and a joint absent from a batch gets NaN samples (written as empty cells).
class SampleCollector {
 public:
  // Appends one batch; fails with DATA_LOSS when the block sizes disagree.
  absl::Status Add(const calib::v1::SampleBatch& batch);

  const MocapTable& mocap() const { return mocap_; }
  const SensorTable& sensors() const { return sensors_; }
  MocapTable TakeMocap() { return std::move(mocap_); }
  SensorTable TakeSensors() { return std::move(sensors_); }

 private:
  // Returns the column of `id`, adding a column to every earlier row if new.
  int64_t MarkerColumn(const std::string& id);
  int64_t JointColumn(const std::string& joint);

  MocapTable mocap_;
  SensorTable sensors_;
  std::map<std::string, int64_t> marker_columns_;
  std::map<std::string, int64_t> joint_columns_;
};

}  // namespace calib::formats

#endif  // CALIB_FORMATS_BATCHING_H_
