#include "server/sample_batches.h"

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace calib::server {
namespace {

using ::testing::HasSubstr;

v1::RobotConfig TwoMarkerConfig() {
  v1::RobotConfig config;
  config.add_markers()->set_id("a");
  config.add_markers()->set_id("b");
  config.add_sensors()->set_joint("J1");
  config.add_sensors()->set_joint("J2");
  return config;
}

// 3 frames of markers a,b (b hidden in frame 1) and 2 samples of J1,J2.
v1::SampleBatch GoodBatch() {
  v1::SampleBatch batch;
  batch.set_seq(4);
  auto* mocap = batch.mutable_mocap();
  mocap->add_marker_ids("a");
  mocap->add_marker_ids("b");
  for (int f = 0; f < 3; ++f) {
    mocap->add_timestamps_s(0.1 * f);
    for (int m = 0; m < 2; ++m) {
      for (int a = 0; a < 3; ++a) mocap->add_positions_m(0.01f * (f + m + a));
      mocap->add_visible(!(f == 1 && m == 1));
    }
  }
  auto* sensors = batch.mutable_sensors();
  sensors->add_joints("J1");
  sensors->add_joints("J2");
  for (int s = 0; s < 2; ++s) {
    sensors->add_timestamps_s(0.001 * s);
    sensors->add_raw(100 + s);
    sensors->add_raw(2000 - s);
  }
  return batch;
}

class BatchCheckerTest : public ::testing::Test {
 protected:
  void ExpectInvalid(const v1::SampleBatch& batch, const std::string& fragment) {
    absl::Status status = checker_.Check(batch);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
    EXPECT_THAT(status.message(), HasSubstr("batch seq=4"));
    EXPECT_THAT(status.message(), HasSubstr(fragment));
  }
  BatchChecker checker_{TwoMarkerConfig(), {.max_batch_bytes = 4096}};
};

TEST_F(BatchCheckerTest, AcceptsAGoodBatch) { EXPECT_TRUE(checker_.Check(GoodBatch()).ok()); }

TEST_F(BatchCheckerTest, RejectsUnknownAndRepeatedColumns) {
  v1::SampleBatch batch = GoodBatch();
  batch.mutable_mocap()->set_marker_ids(1, "zz");
  ExpectInvalid(batch, "mocap.marker_ids[1] = \"zz\": unknown marker id");
  batch = GoodBatch();
  batch.mutable_mocap()->set_marker_ids(1, "a");
  ExpectInvalid(batch, "listed twice");
  batch = GoodBatch();
  batch.mutable_sensors()->set_joints(0, "J9");
  ExpectInvalid(batch, "sensors.joints[0] = \"J9\": unknown joint");
}

TEST_F(BatchCheckerTest, RejectsWrongValueCounts) {
  v1::SampleBatch batch = GoodBatch();
  batch.mutable_mocap()->add_positions_m(1);
  ExpectInvalid(batch, "mocap.positions_m has 19 values; expected 18");
  batch = GoodBatch();
  batch.mutable_mocap()->mutable_visible()->RemoveLast();
  ExpectInvalid(batch, "mocap.visible has 5 values; expected 6");
  batch = GoodBatch();
  batch.mutable_sensors()->add_raw(1);
  ExpectInvalid(batch, "sensors.raw has 5 values; expected 4");
}

TEST_F(BatchCheckerTest, RejectsNonFiniteValuesOnlyWhereTheyMatter) {
  v1::SampleBatch batch = GoodBatch();
  // Frame 1, marker b is invisible: its position is ignored.
  batch.mutable_mocap()->set_positions_m((1 * 2 + 1) * 3 + 1, NAN);
  EXPECT_TRUE(checker_.Check(batch).ok());
  batch.mutable_mocap()->set_positions_m((2 * 2 + 0) * 3 + 2, INFINITY);
  ExpectInvalid(batch, "mocap.positions_m[14] (frame 2, marker \"a\", z)");
  batch = GoodBatch();
  batch.mutable_sensors()->set_raw(3, NAN);
  ExpectInvalid(batch, "sensors.raw[3] (sample 1, joint \"J2\")");
  batch = GoodBatch();
  batch.mutable_mocap()->set_timestamps_s(0, NAN);
  ExpectInvalid(batch, "mocap.timestamps_s[0]");
}

TEST_F(BatchCheckerTest, RejectsTimestampsGoingBackwards) {
  v1::SampleBatch batch = GoodBatch();
  batch.mutable_mocap()->set_timestamps_s(2, 0.05);
  ExpectInvalid(batch, "mocap.timestamps_s[2] = 0.050000 goes backwards");
  batch = GoodBatch();
  batch.mutable_sensors()->set_timestamps_s(1, -1);
  ExpectInvalid(batch, "sensors.timestamps_s[1]");
}

TEST_F(BatchCheckerTest, RejectsEmptyAndOversizedBatches) {
  v1::SampleBatch empty;
  empty.set_seq(4);
  ExpectInvalid(empty, "no mocap frame and no sensor sample");
  v1::SampleBatch big = GoodBatch();
  for (int i = 0; i < 2000; ++i) big.mutable_sensors()->add_raw(1);
  absl::Status status = checker_.Check(big);
  EXPECT_EQ(status.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(status.message(), HasSubstr("limit is 4096 bytes"));
}

TEST_F(BatchCheckerTest, SummariesAggregateIntoSessionStats) {
  v1::SampleBatch first = GoodBatch();
  v1::SampleBatch second = GoodBatch();
  second.set_seq(5);
  for (double& t : *second.mutable_mocap()->mutable_timestamps_s()) t += 1.0;
  for (double& t : *second.mutable_sensors()->mutable_timestamps_s()) t += 1.0;
  second.mutable_sensors()->set_raw(0, 50);
  std::vector<std::string> summaries = {checker_.Summarize(first).SerializeAsString(),
                                        checker_.Summarize(second).SerializeAsString()};
  v1::SessionStats stats = AggregateStats(TwoMarkerConfig(), summaries);
  EXPECT_EQ(stats.batches(), 2);
  EXPECT_EQ(stats.mocap().count(), 6);
  EXPECT_DOUBLE_EQ(stats.mocap().first_timestamp_s(), 0.0);
  EXPECT_DOUBLE_EQ(stats.mocap().last_timestamp_s(), 1.2);
  EXPECT_NEAR(stats.mocap().effective_rate_hz(), 5 / 1.2, 1e-9);
  EXPECT_EQ(stats.sensors().count(), 4);
  ASSERT_EQ(stats.markers_size(), 2);
  EXPECT_EQ(stats.markers(0).visible_frames(), 6);
  EXPECT_EQ(stats.markers(1).visible_frames(), 4);
  EXPECT_NEAR(stats.markers(1).visible_fraction(), 4.0 / 6, 1e-12);
  ASSERT_EQ(stats.joints_size(), 2);
  EXPECT_EQ(stats.joints(0).min_raw(), 50);
  EXPECT_EQ(stats.joints(0).max_raw(), 101);
  EXPECT_EQ(stats.joints(1).max_raw(), 2000);
}

TEST(ContentHashTest, DiffersOnOneByte) {
  EXPECT_EQ(ContentHash("abc"), ContentHash("abc"));
  EXPECT_NE(ContentHash("abc"), ContentHash("abd"));
  // A change in the word-wise part, and a change of length only.
  std::string long_a(1000, 'x'), long_b = long_a;
  long_b[517] = 'y';
  EXPECT_NE(ContentHash(long_a), ContentHash(long_b));
  EXPECT_NE(ContentHash(std::string(16, '\0')), ContentHash(std::string(17, '\0')));
}

}  // namespace
}  // namespace calib::server
