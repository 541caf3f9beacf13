#include "formats/batching.h"

#include <gmock/gmock.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>

#include <cmath>

namespace calib::formats {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::DoubleEq;
using ::testing::ElementsAre;

MocapTable Mocap(int frames, int markers) {
  MocapTable table;
  for (int m = 0; m < markers; ++m) table.marker_ids.push_back("m" + std::to_string(m));
  for (int f = 0; f < frames; ++f) {
    table.timestamps_s.push_back(f * 0.01);
    for (int m = 0; m < markers; ++m) {
      bool visible = (f + m) % 5 != 0;
      table.visible.push_back(visible);
      for (int axis = 0; axis < 3; ++axis) {
        table.positions_m.push_back(visible ? f + m * 0.1f + axis * 0.01f : 0.0f);
      }
    }
  }
  return table;
}

SensorTable Sensors(int samples, int joints) {
  SensorTable table;
  for (int j = 0; j < joints; ++j) table.joints.push_back("J" + std::to_string(j));
  for (int s = 0; s < samples; ++s) {
    table.timestamps_s.push_back(s * 0.004);
    for (int j = 0; j < joints; ++j) table.raw.push_back(s * 10 + j);
  }
  return table;
}

TEST(SampleBatcherTest, SpreadsBothStreamsSoTheyEndTogether) {
  const MocapTable mocap = Mocap(2500, 2);
  const SensorTable sensors = Sensors(5001, 3);
  SampleBatcher batcher(&mocap, &sensors, 1024);
  ASSERT_EQ(batcher.num_batches(), 3);
  int64_t frames = 0, samples = 0;
  for (int64_t seq = 0; seq < 3; ++seq) {
    RowRange m = batcher.MocapRange(seq);
    RowRange s = batcher.SensorRange(seq);
    EXPECT_EQ(m.begin, frames);
    EXPECT_EQ(s.begin, samples);
    EXPECT_LE(m.size(), 1024);
    frames = m.end;
    samples = s.end;
  }
  EXPECT_EQ(frames, 2500);
  EXPECT_EQ(samples, 5001);
  EXPECT_EQ(batcher.MocapRange(0).size(), 833);
  EXPECT_EQ(batcher.SensorRange(2).size(), 1667);
}

TEST(SampleBatcherTest, BuildsColumnLayoutBatches) {
  const MocapTable mocap = Mocap(10, 2);
  const SensorTable sensors = Sensors(20, 3);
  SampleBatcher batcher(&mocap, &sensors, 4);
  ASSERT_EQ(batcher.num_batches(), 3);
  calib::v1::SampleBatch batch = batcher.Batch(1);
  EXPECT_EQ(batch.seq(), 1);
  // Frames [3, 6), samples [6, 13).
  EXPECT_THAT(batch.mocap().marker_ids(), ElementsAre("m0", "m1"));
  EXPECT_THAT(batch.mocap().timestamps_s(),
              ElementsAre(DoubleEq(0.03), DoubleEq(0.04), DoubleEq(0.05)));
  EXPECT_EQ(batch.mocap().positions_m_size(), 3 * 2 * 3);
  EXPECT_EQ(batch.mocap().positions_m(0), 3.0f);
  EXPECT_THAT(batch.mocap().visible(), ElementsAre(true, true, true, false, false, true));
  EXPECT_THAT(batch.sensors().joints(), ElementsAre("J0", "J1", "J2"));
  EXPECT_EQ(batch.sensors().timestamps_s_size(), 7);
  EXPECT_EQ(batch.sensors().raw(0), 60.0f);
  EXPECT_EQ(batch.sensors().raw_size(), 21);
}

TEST(SampleBatcherTest, IsDeterministic) {
  const MocapTable mocap = Mocap(3000, 4);
  const SensorTable sensors = Sensors(7000, 5);
  SampleBatcher first(&mocap, &sensors);
  // A second batcher over copies, as a resumed upload re-reads the files.
  const MocapTable mocap_copy = mocap;
  const SensorTable sensors_copy = sensors;
  SampleBatcher second(&mocap_copy, &sensors_copy);
  ASSERT_EQ(first.num_batches(), second.num_batches());
  for (int64_t seq = 0; seq < first.num_batches(); ++seq) {
    EXPECT_TRUE(MessageDifferencer::Equals(first.Batch(seq), second.Batch(seq))) << seq;
  }
}

TEST(SampleBatcherTest, OneStreamOnly) {
  const SensorTable sensors = Sensors(10000, 2);
  SampleBatcher batcher(nullptr, &sensors, 1024);
  // 4 sensor samples per mocap frame of batch size.
  EXPECT_EQ(batcher.num_batches(), 3);
  EXPECT_FALSE(batcher.Batch(0).has_mocap());
  EXPECT_EQ(batcher.Batch(0).sensors().timestamps_s_size(), 3333);

  const MocapTable mocap = Mocap(100, 1);
  SampleBatcher mocap_only(&mocap, nullptr, 1024);
  EXPECT_EQ(mocap_only.num_batches(), 1);
  EXPECT_FALSE(mocap_only.Batch(0).has_sensors());
}

TEST(SampleBatcherTest, EmptyTablesMakeNoBatches) {
  const MocapTable mocap = Mocap(0, 3);
  SampleBatcher batcher(&mocap, nullptr);
  EXPECT_EQ(batcher.num_batches(), 0);
  EXPECT_EQ(SampleBatcher(nullptr, nullptr).num_batches(), 0);
}

TEST(SampleBatcherTest, ShortStreamLeavesSomeBlocksUnset) {
  const MocapTable mocap = Mocap(3000, 1);
  const SensorTable sensors = Sensors(1, 1);
  SampleBatcher batcher(&mocap, &sensors, 1024);
  ASSERT_EQ(batcher.num_batches(), 3);
  EXPECT_FALSE(batcher.Batch(0).has_sensors());
  EXPECT_FALSE(batcher.Batch(1).has_sensors());
  EXPECT_EQ(batcher.Batch(2).sensors().timestamps_s_size(), 1);
}

TEST(SampleBatcherTest, KeepsBatchesSmallForManyMarkers) {
  // 1024 frames x 1000 markers is ~13 MB: split further.
  const MocapTable mocap = Mocap(1024, 1000);
  SampleBatcher batcher(&mocap, nullptr, 1024);
  EXPECT_EQ(batcher.num_batches(), 4);
}

TEST(SampleCollectorTest, RebuildsTablesFromBatches) {
  const MocapTable mocap = Mocap(2100, 3);
  const SensorTable sensors = Sensors(4000, 2);
  SampleBatcher batcher(&mocap, &sensors, 500);
  SampleCollector collector;
  for (int64_t seq = 0; seq < batcher.num_batches(); ++seq) {
    ASSERT_TRUE(collector.Add(batcher.Batch(seq)).ok());
  }
  EXPECT_EQ(collector.mocap().marker_ids, mocap.marker_ids);
  EXPECT_EQ(collector.mocap().timestamps_s, mocap.timestamps_s);
  EXPECT_EQ(collector.mocap().positions_m, mocap.positions_m);
  EXPECT_EQ(collector.mocap().visible, mocap.visible);
  EXPECT_EQ(collector.sensors().joints, sensors.joints);
  EXPECT_EQ(collector.sensors().raw, sensors.raw);
}

TEST(SampleCollectorTest, UnionsColumnsAcrossBatches) {
  calib::v1::SampleBatch first;
  first.mutable_mocap()->add_marker_ids("a");
  first.mutable_mocap()->add_timestamps_s(0);
  for (float v : {1.0f, 2.0f, 3.0f}) first.mutable_mocap()->add_positions_m(v);
  first.mutable_mocap()->add_visible(true);
  first.mutable_sensors()->add_joints("J");
  first.mutable_sensors()->add_timestamps_s(0);
  first.mutable_sensors()->add_raw(5);

  calib::v1::SampleBatch second;
  second.set_seq(1);
  second.mutable_mocap()->add_marker_ids("b");
  second.mutable_mocap()->add_timestamps_s(1);
  for (float v : {4.0f, 5.0f, 6.0f}) second.mutable_mocap()->add_positions_m(v);
  second.mutable_mocap()->add_visible(true);
  second.mutable_sensors()->add_joints("K");
  second.mutable_sensors()->add_timestamps_s(1);
  second.mutable_sensors()->add_raw(7);

  SampleCollector collector;
  ASSERT_TRUE(collector.Add(first).ok());
  ASSERT_TRUE(collector.Add(second).ok());
  EXPECT_THAT(collector.mocap().marker_ids, ElementsAre("a", "b"));
  EXPECT_THAT(collector.mocap().visible, ElementsAre(1, 0, 0, 1));
  EXPECT_THAT(collector.mocap().positions_m, ElementsAre(1, 2, 3, 0, 0, 0, 0, 0, 0, 4, 5, 6));
  EXPECT_THAT(collector.sensors().joints, ElementsAre("J", "K"));
  const std::vector<float>& raw = collector.sensors().raw;
  ASSERT_EQ(raw.size(), 4u);
  EXPECT_EQ(raw[0], 5);
  EXPECT_TRUE(std::isnan(raw[1]));
  EXPECT_TRUE(std::isnan(raw[2]));
  EXPECT_EQ(raw[3], 7);
}

TEST(SampleCollectorTest, RejectsInconsistentBlocks) {
  calib::v1::SampleBatch batch;
  batch.set_seq(4);
  batch.mutable_mocap()->add_marker_ids("a");
  batch.mutable_mocap()->add_timestamps_s(0);
  batch.mutable_mocap()->add_positions_m(1);
  SampleCollector collector;
  absl::Status status = collector.Add(batch);
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(status.message(),
            "batch 4: mocap block has 1 frames x 1 markers but 1 positions and 0 visibility flags");
  EXPECT_EQ(collector.mocap().frames(), 0);
}

}  // namespace
}  // namespace calib::formats
