// LoadSessionData on a real SQLite file: a long session is loaded as the
// windows SessionWindows plans (only those frames and samples stored), a
// short one whole, and the default keeps everything.
#include "server/calibration_runner.h"

#include <gtest/gtest.h>

#include <cmath>

#include "calib/internal/batch_summary.pb.h"
#include "server/sample_batches.h"
#include "storage/test_util.h"

namespace calib::server {
namespace {

constexpr double kMocapHz = 50, kSensorHz = 200;

class LoadSessionDataTest : public storage::testing::DatabaseTestBase {
 protected:
  void SetUp() override {
    DatabaseTestBase::SetUp();
    ASSERT_TRUE(db_->CreateRobot({.id = "h", .body = "x"}).get().ok());
  }

  // A tracking session of `seconds`, in 1 s batches: marker "m" at x = frame
  // time, joint "J" raw = sample index.
  void Store(const std::string& id, int seconds) {
    v1::Session meta;
    meta.set_kind(v1::Session::TRACKING);
    ASSERT_TRUE(db_->CreateSession({.robot_id = "h", .id = id, .body = meta.SerializeAsString()})
                    .get()
                    .ok());
    for (int b = 0; b < seconds; ++b) {
      v1::SampleBatch batch;
      batch.set_seq(b);
      v1::MocapBlock* mocap = batch.mutable_mocap();
      mocap->add_marker_ids("m");
      for (int f = 0; f < kMocapHz; ++f) {
        const double t = b + f / kMocapHz;
        mocap->add_timestamps_s(t);
        mocap->add_positions_m(static_cast<float>(t));
        mocap->add_positions_m(0);
        mocap->add_positions_m(0);
        mocap->add_visible(true);
      }
      v1::SensorBlock* sensors = batch.mutable_sensors();
      sensors->add_joints("J");
      for (int i = 0; i < kSensorHz; ++i) {
        sensors->add_timestamps_s(b + i / kSensorHz);
        sensors->add_raw(static_cast<float>(b * kSensorHz + i));
      }
      internal::BatchSummary summary;
      summary.set_mocap_frames(mocap->timestamps_s_size());
      summary.set_mocap_first_s(mocap->timestamps_s(0));
      summary.set_mocap_last_s(mocap->timestamps_s(mocap->timestamps_s_size() - 1));
      summary.set_sensor_samples(sensors->timestamps_s_size());
      const std::string payload = batch.SerializeAsString();
      storage::BatchRow row{.robot_id = "h",
                            .session_id = id,
                            .seq = b,
                            .payload = payload,
                            .summary = summary.SerializeAsString(),
                            .content_hash = ContentHash(payload),
                            .mocap_frames = summary.mocap_frames(),
                            .sensor_samples = summary.sensor_samples(),
                            .mocap_first_s = summary.mocap_first_s(),
                            .mocap_last_s = summary.mocap_last_s(),
                            .sensor_first_s = sensors->timestamps_s(0),
                            .sensor_last_s = sensors->timestamps_s(kSensorHz - 1)};
      absl::StatusOr<storage::AppendResult> r = db_->AppendBatch(row).get();
      ASSERT_TRUE(r.ok()) << r.status();
    }
    ASSERT_TRUE(db_->SealSession("h", id).get().ok());
  }
};

TEST_F(LoadSessionDataTest, LongSessionKeepsOnlyThePlannedWindows) {
  Store("long", 100);
  const pipeline::SessionWindowOptions wo{.max_kept_s = 20, .chunk_s = 5};
  absl::StatusOr<pipeline::SessionData> s = LoadSessionData(*db_, "h", "long", wo);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(s->Validate().ok()) << s->Validate();
  const pipeline::SessionWindows w = pipeline::SessionWindows::Plan(0, 100 - 1 / kMocapHz, wo);
  ASSERT_EQ(w.chunks().size(), 4u);
  // Every kept frame and sample is one the plan keeps, with its own values,
  // and none the plan keeps is missing.
  int64_t planned_frames = 0, planned_samples = 0;
  for (int f = 0; f < 100 * kMocapHz; ++f) planned_frames += w.KeepFrame(f / kMocapHz);
  for (int i = 0; i < 100 * kSensorHz; ++i) planned_samples += w.KeepSample(i / kSensorHz);
  EXPECT_EQ(s->num_frames(), planned_frames);
  EXPECT_EQ(s->num_samples(), planned_samples);
  EXPECT_NEAR(static_cast<double>(s->num_frames()), 20 * kMocapHz, 8);
  EXPECT_LT(s->num_samples(), 21 * kSensorHz);
  for (int64_t f = 0; f < s->num_frames(); ++f) {
    EXPECT_TRUE(w.KeepFrame(s->mocap_timestamps_s[f]));
    EXPECT_FLOAT_EQ(s->positions_m[3 * f], static_cast<float>(s->mocap_timestamps_s[f]));
  }
  for (int64_t i = 0; i < s->num_samples(); ++i) {
    EXPECT_EQ(s->raw[i], std::round(s->sensor_timestamps_s[i] * kSensorHz));
  }
}

TEST_F(LoadSessionDataTest, ShortSessionAndDefaultLoadEverything) {
  Store("s", 10);
  absl::StatusOr<pipeline::SessionData> s =
      LoadSessionData(*db_, "h", "s", {.max_kept_s = 20, .chunk_s = 5});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->num_frames(), 10 * kMocapHz);
  EXPECT_EQ(s->num_samples(), 10 * kSensorHz);
  absl::StatusOr<pipeline::SessionData> all = LoadSessionData(*db_, "h", "s");
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->num_samples(), 10 * kSensorHz);
}

// A TRACKING session's frames beyond max_frames: an even stride from frame
// 0 (500 frames, at most 100: every 5th), every sensor sample kept.
TEST_F(LoadSessionDataTest, FrameStrideKeepsEveryKthFrameAndAllSamples) {
  Store("s", 10);
  absl::StatusOr<pipeline::SessionData> s = LoadSessionData(*db_, "h", "s", {.max_frames = 100});
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(s->Validate().ok()) << s->Validate();
  ASSERT_EQ(s->num_frames(), 100);
  EXPECT_EQ(s->num_samples(), 10 * kSensorHz);
  for (int64_t f = 0; f < s->num_frames(); ++f) {
    EXPECT_DOUBLE_EQ(s->mocap_timestamps_s[f], 5 * f / kMocapHz) << f;
    EXPECT_FLOAT_EQ(s->positions_m[3 * f], static_cast<float>(s->mocap_timestamps_s[f]));
  }
  // The job's windows stride at the final pass's budget.
  EXPECT_EQ(JobSessionWindows({}).max_frames,
            pipeline::TrackingOptions().max_fit_frames_per_session);
}

TEST_F(LoadSessionDataTest, JobWindowsFollowTheRequest) {
  v1::CalibrationOptions o;
  pipeline::SessionWindowOptions w = JobSessionWindows(o);
  EXPECT_EQ(w.min_offset_s, align::ClockOffsetOptions().search_min_s);
  EXPECT_EQ(w.max_offset_s, align::ClockOffsetOptions().search_max_s);
  EXPECT_GT(w.max_kept_s, 0);
  o.set_clock_offset_s(0.25);
  w = JobSessionWindows(o);
  EXPECT_EQ(w.min_offset_s, 0.25);
  EXPECT_EQ(w.max_offset_s, 0.25);
  EXPECT_EQ(LoadSessionData(*db_, "h", "s", {.chunk_s = -1}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace calib::server
