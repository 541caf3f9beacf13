#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "storage/database.h"
#include "storage/test_util.h"

namespace calib::storage {
namespace {

using ::calib::storage::testing::Robot;

CalibrationRow Calibration(const std::string& robot_id, const std::string& id) {
  CalibrationRow row;
  row.robot_id = robot_id;
  row.id = id;
  row.body = "body-" + id;
  return row;
}

class ActiveCalibrationTest : public ::calib::storage::testing::DatabaseTestBase {
 protected:
  void SetUp() override {
    DatabaseTestBase::SetUp();
    ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
    for (const char* id : {"c1", "c2", "queued"}) {
      ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-1", id)).get().ok());
    }
    for (const char* id : {"c1", "c2"}) {
      ASSERT_TRUE(db_->StartCalibration("hand-1", id).get().ok());
      ASSERT_TRUE(
          db_->FinishCalibration("hand-1", id, CalibrationState::kSucceeded, 0, "", "r").get().ok());
    }
  }

  absl::StatusOr<ActiveCalibrationChangeRow> Set(const std::string& id,
                                                 const std::string& reason = "") {
    return db_->SetActiveCalibration("hand-1", id, "tok-1 (admin)", reason).get();
  }
};

TEST_F(ActiveCalibrationTest, NoneUntilSetThenEveryChangeIsRecorded) {
  absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> active =
      db_->GetActiveCalibration("hand-1");
  ASSERT_TRUE(active.ok()) << active.status();
  EXPECT_FALSE(active->has_value());

  absl::StatusOr<ActiveCalibrationChangeRow> first = Set("c1", "first calibration");
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->change_id, 1);
  EXPECT_EQ(first->from_id, "");
  EXPECT_EQ(first->to_id, "c1");
  EXPECT_GT(first->time_us, 0);
  EXPECT_TRUE(first->recorded);

  // Setting it again records nothing and returns the change that made it.
  absl::StatusOr<ActiveCalibrationChangeRow> again = Set("c1", "ignored");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->change_id, 1);
  EXPECT_EQ(again->reason, "first calibration");
  EXPECT_FALSE(again->recorded);

  ASSERT_TRUE(Set("c2", "FFJ3 repaired").ok());
  ASSERT_TRUE(Set("", "back to the jig tables").ok());

  // History survives a restart, oldest first.
  Reopen();
  absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> changes =
      db_->ListActiveCalibrationChanges("hand-1");
  ASSERT_TRUE(changes.ok()) << changes.status();
  ASSERT_EQ(changes->size(), 3u);
  EXPECT_EQ((*changes)[1].from_id, "c1");
  EXPECT_EQ((*changes)[1].to_id, "c2");
  EXPECT_EQ((*changes)[1].reason, "FFJ3 repaired");
  EXPECT_EQ((*changes)[1].principal, "tok-1 (admin)");
  EXPECT_EQ((*changes)[2].from_id, "c2");
  EXPECT_EQ((*changes)[2].to_id, "");
  active = db_->GetActiveCalibration("hand-1");
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->change_id, 3);
  EXPECT_EQ((*active)->to_id, "");
}

TEST_F(ActiveCalibrationTest, OnlyASucceededCalibrationOfTheRobot) {
  EXPECT_EQ(Set("queued").status(),
            absl::FailedPreconditionError(
                "calibration \"robots/hand-1/calibrations/queued\" has not succeeded; only a "
                "SUCCEEDED calibration can be active"));
  EXPECT_EQ(Set("nope").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(db_->SetActiveCalibration("hand-9", "c1", "p", "").get().status(),
            absl::NotFoundError("robot \"hand-9\" not found"));
  EXPECT_EQ(db_->GetActiveCalibration("hand-9").status().code(), absl::StatusCode::kNotFound);
  // Nothing was recorded by the refusals.
  absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> changes =
      db_->ListActiveCalibrationChanges("hand-1");
  ASSERT_TRUE(changes.ok());
  EXPECT_TRUE(changes->empty());
}

TEST_F(ActiveCalibrationTest, TheHistoryGoesWithTheRobot) {
  ASSERT_TRUE(Set("c1").ok());
  ASSERT_TRUE(db_->DeleteRobot("hand-1", /*force=*/true).get().ok());
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
  absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> active =
      db_->GetActiveCalibration("hand-1");
  ASSERT_TRUE(active.ok());
  EXPECT_FALSE(active->has_value()) << "a new robot with the old id starts without one";
}

}  // namespace
}  // namespace calib::storage
