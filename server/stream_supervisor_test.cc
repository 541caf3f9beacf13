#include "server/stream_supervisor.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <vector>

#include "absl/synchronization/notification.h"

namespace calib::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

class CountingStream : public SupervisedStream {
 public:
  void OnTick(absl::Time) override {
    if (++ticks_ == 1) first_tick_.Notify();
  }
  absl::Notification first_tick_;
  int ticks_ = 0;  // supervisor thread only, read after Release
};

StreamLimits Small() {
  return {.max_streams_per_principal = 2, .max_streams_total = 3};
}

TEST(StreamSupervisorTest, PerPrincipalLimitNamesItsFlag) {
  StreamSupervisor supervisor(Small(), nullptr);
  CountingStream a, b, c;
  ASSERT_TRUE(supervisor.Admit("tok-1", &a).ok());
  ASSERT_TRUE(supervisor.Admit("tok-1", &b).ok());
  absl::Status third = supervisor.Admit("tok-1", &c);
  EXPECT_EQ(third.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(third.message(), HasSubstr("--max-streams-per-token"));
  // Another principal is not affected, and a release frees the slot.
  CountingStream d;
  EXPECT_TRUE(supervisor.Admit("tok-2", &d).ok());
  supervisor.Release(&a);
  EXPECT_TRUE(supervisor.Admit("tok-1", &c).ok()) << "the released slot is free again";
  supervisor.Release(&b);
  supervisor.Release(&c);
  supervisor.Release(&d);
  EXPECT_EQ(supervisor.open_streams(), 0);
}

TEST(StreamSupervisorTest, TotalLimitReportsCapacityBothWays) {
  std::vector<bool> capacity;  // called on this thread only (Admit/Release)
  StreamSupervisor supervisor(Small(), [&](bool ok) { capacity.push_back(ok); });
  CountingStream a, b, c, d;
  ASSERT_TRUE(supervisor.Admit("tok-1", &a).ok());
  ASSERT_TRUE(supervisor.Admit("tok-2", &b).ok());
  EXPECT_TRUE(capacity.empty());
  ASSERT_TRUE(supervisor.Admit("tok-3", &c).ok());
  EXPECT_THAT(capacity, ElementsAre(false));
  absl::Status full = supervisor.Admit("tok-4", &d);
  EXPECT_EQ(full.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(full.message(), HasSubstr("--max-streams)"));
  supervisor.Release(&b);
  EXPECT_THAT(capacity, ElementsAre(false, true));
  supervisor.Release(&a);
  supervisor.Release(&c);
  EXPECT_THAT(capacity, ElementsAre(false, true)) << "only the crossing is reported";
}

TEST(StreamSupervisorTest, TicksAdmittedStreamsAndNotReleasedOnes) {
  StreamSupervisor supervisor({.tick = absl::Milliseconds(1)}, nullptr);
  CountingStream ticked, released;
  ASSERT_TRUE(supervisor.Admit("tok-1", &released).ok());
  supervisor.Release(&released);
  ASSERT_TRUE(supervisor.Admit("tok-1", &ticked).ok());
  ticked.first_tick_.WaitForNotification();
  supervisor.Release(&ticked);
  const int after_release = ticked.ticks_;
  supervisor.Wake();
  // Another stream's first tick proves a later tick ran.
  CountingStream witness;
  ASSERT_TRUE(supervisor.Admit("tok-2", &witness).ok());
  witness.first_tick_.WaitForNotification();
  supervisor.Release(&witness);
  EXPECT_EQ(ticked.ticks_, after_release);
  EXPECT_EQ(released.ticks_, 0);
  // Releasing an unknown stream is a no-op.
  supervisor.Release(&released);
}

TEST(StreamSupervisorTest, ValidateNamesFieldValueAndRule) {
  StreamLimits limits;
  EXPECT_TRUE(limits.Validate().ok());
  limits.max_streams_per_principal = 0;
  EXPECT_THAT(limits.Validate().message(), HasSubstr("max_streams_per_principal is 0"));
  limits = {.max_streams_per_principal = 10, .max_streams_total = 5};
  EXPECT_THAT(limits.Validate().message(), HasSubstr("max_streams_total is 5"));
  limits = {.idle_timeout = absl::ZeroDuration()};
  EXPECT_THAT(limits.Validate().message(), HasSubstr("idle_timeout is 0; must be > 0"));
  limits = {.idle_timeout = absl::Seconds(1), .tick = absl::Seconds(2)};
  EXPECT_THAT(limits.Validate().message(), HasSubstr("tick is 2s"));
}

}  // namespace
}  // namespace calib::server
