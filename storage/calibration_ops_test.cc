// Database: calibration jobs (create, state machine, cancel, recovery,
// results), their interplay with robot/session deletion, and the migration
// of a version-1 file.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "storage/database.h"
#include "storage/migrations.h"
#include "storage/ops.h"
#include "storage/sqlite.h"
#include "storage/test_util.h"

namespace calib::storage {
namespace {

constexpr int kMaxAttempts = 3;

using ::calib::pipeline::Stage;
using ::calib::storage::testing::Batch;
using ::calib::storage::testing::DatabaseTestBase;
using ::calib::storage::testing::RawDb;
using ::calib::storage::testing::Robot;
using ::calib::storage::testing::ScratchDir;
using ::calib::storage::testing::Session;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

CalibrationRow Calibration(const std::string& robot_id, const std::string& id,
                           const std::string& request_id = "") {
  CalibrationRow row;
  row.robot_id = robot_id;
  row.id = id;
  row.request_id = request_id;
  row.body = "calibration-body-" + id;
  return row;
}

std::vector<std::string> Ids(const std::vector<CalibrationRow>& rows) {
  std::vector<std::string> ids;
  for (const CalibrationRow& row : rows) ids.push_back(row.robot_id + "/" + row.id);
  return ids;
}

std::string Name(const std::string& id) {
  return "calibration \"robots/hand-1/calibrations/" + id + "\"";
}

class CalibrationTest : public DatabaseTestBase {
 protected:
  void SetUp() override {
    DatabaseTestBase::SetUp();
    ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
  }

  // Creates hand-1's calibration `id` (QUEUED).
  void Create(const std::string& id) {
    absl::StatusOr<CalibrationRow> created =
        db_->CreateCalibration(Calibration("hand-1", id)).get();
    ASSERT_TRUE(created.ok()) << created.status();
  }

  // Creates and starts hand-1's calibration `id` (RUNNING).
  void CreateRunning(const std::string& id) {
    Create(id);
    absl::StatusOr<CalibrationRow> started = db_->StartCalibration("hand-1", id).get();
    ASSERT_TRUE(started.ok()) << started.status();
  }

  CalibrationRow Get(const std::string& id) {
    absl::StatusOr<CalibrationRow> row = db_->GetCalibration("hand-1", id);
    EXPECT_TRUE(row.ok()) << row.status();
    return row.ok() ? *row : CalibrationRow();
  }

  absl::Status Finish(const std::string& id, CalibrationState state, int error_code = 0,
                      const std::string& message = "", const std::string& result = "",
                      const std::string& summary = "") {
    return db_->FinishCalibration("hand-1", id, state, error_code, message, result, summary).get();
  }
};

// --- Create / Get -------------------------------------------------------------

TEST_F(CalibrationTest, CreateThenGet) {
  CalibrationRow row = Calibration("hand-1", "c1", "req-1");
  row.body = std::string("\0\xff\x01sessions\0", 12);
  // Everything but the identity and the body is the store's to set.
  row.state = CalibrationState::kSucceeded;
  row.stage = Stage::kDone;
  row.progress = 0.5;
  row.start_time_us = row.finish_time_us = 7;
  row.error_code = 3;
  row.error_message = "boom";
  row.attempts = 4;
  row.cancel_requested = true;
  row.summary = "summary";
  absl::StatusOr<CalibrationRow> created = db_->CreateCalibration(row).get();
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_EQ(created->state, CalibrationState::kQueued);
  EXPECT_EQ(created->stage, Stage::kQueued);
  EXPECT_EQ(created->progress, 0);
  EXPECT_GT(created->create_time_us, 0);
  EXPECT_EQ(created->start_time_us, 0);
  EXPECT_EQ(created->finish_time_us, 0);
  EXPECT_EQ(created->error_code, 0);
  EXPECT_EQ(created->error_message, "");
  EXPECT_EQ(created->attempts, 0);
  EXPECT_FALSE(created->cancel_requested);
  EXPECT_EQ(created->summary, "");

  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.robot_id, "hand-1");
  EXPECT_EQ(got.id, "c1");
  EXPECT_EQ(got.request_id, "req-1");
  EXPECT_EQ(got.body, row.body);
  EXPECT_EQ(got.state, CalibrationState::kQueued);
  EXPECT_EQ(got.stage, Stage::kQueued);
  EXPECT_EQ(got.create_time_us, created->create_time_us);
  EXPECT_FALSE(got.cancel_requested);
}

TEST_F(CalibrationTest, CreateErrors) {
  EXPECT_EQ(db_->CreateCalibration(Calibration("", "c1")).get().status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->CreateCalibration(Calibration("hand-1", "")).get().status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->CreateCalibration(Calibration("hand-9", "c1")).get().status(),
            absl::NotFoundError("robot \"hand-9\" not found"));

  ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-1", "c1", "req-1")).get().ok());
  EXPECT_EQ(db_->CreateCalibration(Calibration("hand-1", "c1", "req-2")).get().status(),
            absl::AlreadyExistsError(Name("c1") + " already exists"));
  // An empty request_id never matches, not even another empty one.
  Create("c2");
  EXPECT_EQ(db_->CreateCalibration(Calibration("hand-1", "c2")).get().status().code(),
            absl::StatusCode::kAlreadyExists);
}

TEST_F(CalibrationTest, RetryWithSameRequestIdReturnsStoredRow) {
  absl::StatusOr<CalibrationRow> first =
      db_->CreateCalibration(Calibration("hand-1", "c1", "req-1")).get();
  ASSERT_TRUE(first.ok());
  ASSERT_TRUE(db_->StartCalibration("hand-1", "c1").get().ok());
  CalibrationRow retry = Calibration("hand-1", "c1", "req-1");
  retry.body = "different body";
  absl::StatusOr<CalibrationRow> second = db_->CreateCalibration(retry).get();
  ASSERT_TRUE(second.ok()) << second.status();
  // The stored row as it is now: the retry neither resets nor re-queues it.
  EXPECT_EQ(second->body, first->body);
  EXPECT_EQ(second->create_time_us, first->create_time_us);
  EXPECT_EQ(second->state, CalibrationState::kRunning);
  EXPECT_EQ(second->attempts, 1);
  // Ids and request ids are scoped to their robot.
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  absl::StatusOr<CalibrationRow> other =
      db_->CreateCalibration(Calibration("hand-2", "c1", "req-1")).get();
  ASSERT_TRUE(other.ok()) << other.status();
  EXPECT_EQ(other->state, CalibrationState::kQueued);
}

TEST_F(CalibrationTest, MissingIsNotFoundByName) {
  EXPECT_EQ(db_->GetCalibration("hand-1", "c1").status(),
            absl::NotFoundError(Name("c1") + " not found"));
  EXPECT_EQ(db_->GetCalibration("hand-9", "c1").status().code(), absl::StatusCode::kNotFound);
}

// --- Lists --------------------------------------------------------------------

TEST_F(CalibrationTest, ListPagesByIdWithStateFilter) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  for (const char* id : {"c3", "c1", "c5", "c2", "c4"}) Create(id);
  ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-2", "c0")).get().ok());
  ASSERT_TRUE(db_->StartCalibration("hand-1", "c2").get().ok());
  ASSERT_TRUE(db_->StartCalibration("hand-1", "c4").get().ok());
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "c5").get().ok());

  auto list = [&](const std::string& after_id, int limit,
                  std::optional<CalibrationState> state) -> std::vector<std::string> {
    absl::StatusOr<std::vector<CalibrationRow>> rows =
        db_->ListCalibrations("hand-1", after_id, limit, state);
    EXPECT_TRUE(rows.ok()) << rows.status();
    return rows.ok() ? Ids(*rows) : std::vector<std::string>{"error"};
  };
  EXPECT_THAT(list("", 2, std::nullopt), ElementsAre("hand-1/c1", "hand-1/c2"));
  EXPECT_THAT(list("c2", 2, std::nullopt), ElementsAre("hand-1/c3", "hand-1/c4"));
  EXPECT_THAT(list("c4", 2, std::nullopt), ElementsAre("hand-1/c5"));
  EXPECT_THAT(list("c5", 2, std::nullopt), IsEmpty());
  EXPECT_THAT(list("", 0, std::nullopt), IsEmpty());
  // The filter applies before the limit, so pages stay full.
  EXPECT_THAT(list("", 1, CalibrationState::kRunning), ElementsAre("hand-1/c2"));
  EXPECT_THAT(list("c2", 1, CalibrationState::kRunning), ElementsAre("hand-1/c4"));
  EXPECT_THAT(list("", 10, CalibrationState::kQueued), ElementsAre("hand-1/c1", "hand-1/c3"));
  EXPECT_THAT(list("", 10, CalibrationState::kCancelled), ElementsAre("hand-1/c5"));
  EXPECT_THAT(list("", 10, CalibrationState::kSucceeded), IsEmpty());

  EXPECT_EQ(db_->ListCalibrations("hand-1", "", -1, std::nullopt).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->ListCalibrations("hand-1", "", 10, static_cast<CalibrationState>(0)).status(),
            absl::InvalidArgumentError("state filter is 0; must be 1..5"));
  EXPECT_EQ(db_->ListCalibrations("hand-9", "", 10, std::nullopt).status(),
            absl::NotFoundError("robot \"hand-9\" not found"));
  // A robot without calibrations lists nothing, not NOT_FOUND.
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-3")).get().ok());
  EXPECT_THAT(Ids(*db_->ListCalibrations("hand-3", "", 10, std::nullopt)), IsEmpty());
}

TEST_F(CalibrationTest, ListInStateIsOldestFirstOverAllRobots) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-2", "z")).get().ok());
  Create("b");
  ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-2", "a")).get().ok());
  Create("a");
  ASSERT_TRUE(db_->StartCalibration("hand-1", "b").get().ok());

  absl::StatusOr<std::vector<CalibrationRow>> queued =
      db_->ListCalibrationsInState(CalibrationState::kQueued);
  ASSERT_TRUE(queued.ok()) << queued.status();
  EXPECT_THAT(Ids(*queued), ElementsAre("hand-2/z", "hand-2/a", "hand-1/a"));
  EXPECT_THAT(Ids(*db_->ListCalibrationsInState(CalibrationState::kRunning)),
              ElementsAre("hand-1/b"));
  EXPECT_THAT(Ids(*db_->ListCalibrationsInState(CalibrationState::kFailed)), IsEmpty());

  // The order is by create_time, not by insertion: make hand-1/a the oldest
  // and tie hand-2/a with hand-2/z (a tie keeps creation order).
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("UPDATE calibrations SET create_time_us = 5 WHERE robot_id = 'hand-1'"),
              SQLITE_OK);
    ASSERT_EQ(raw.Exec("UPDATE calibrations SET create_time_us = 9 WHERE robot_id = 'hand-2'"),
              SQLITE_OK);
  }
  EXPECT_THAT(Ids(*db_->ListCalibrationsInState(CalibrationState::kQueued)),
              ElementsAre("hand-1/a", "hand-2/z", "hand-2/a"));

  EXPECT_EQ(db_->ListCalibrationsInState(static_cast<CalibrationState>(6)).status(),
            absl::InvalidArgumentError("state is 6; must be 1..5"));
}

// --- State machine -------------------------------------------------------------

TEST_F(CalibrationTest, StartTakesQueuedOnly) {
  Create("c1");
  const int64_t create_time_us = Get("c1").create_time_us;
  absl::StatusOr<CalibrationRow> started = db_->StartCalibration("hand-1", "c1").get();
  ASSERT_TRUE(started.ok()) << started.status();
  EXPECT_EQ(started->state, CalibrationState::kRunning);
  EXPECT_EQ(started->attempts, 1);
  EXPECT_GE(started->start_time_us, create_time_us);
  EXPECT_EQ(started->stage, Stage::kLoading);
  EXPECT_EQ(started->progress, 0);
  EXPECT_EQ(started->body, "calibration-body-c1");
  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.state, CalibrationState::kRunning);
  EXPECT_EQ(got.start_time_us, started->start_time_us);
  EXPECT_EQ(got.attempts, 1);

  EXPECT_EQ(db_->StartCalibration("hand-1", "c1").get().status(),
            absl::FailedPreconditionError(Name("c1") +
                                          " is RUNNING; only a QUEUED calibration can start"));
  EXPECT_EQ(Get("c1").attempts, 1);  // the refused start changed nothing
  EXPECT_EQ(db_->StartCalibration("hand-1", "c9").get().status(),
            absl::NotFoundError(Name("c9") + " not found"));
}

// Two workers racing for one job: the writer orders them, the second loses.
TEST_F(CalibrationTest, SecondStartLoses) {
  Create("c1");
  auto first = db_->StartCalibration("hand-1", "c1");
  auto second = db_->StartCalibration("hand-1", "c1");
  EXPECT_TRUE(first.get().ok());
  EXPECT_EQ(second.get().status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(Get("c1").attempts, 1);
}

TEST_F(CalibrationTest, ProgressOnlyWhileRunning) {
  Create("c1");
  EXPECT_EQ(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kAlignment, 0.2).get().status(),
            absl::FailedPreconditionError(
                Name("c1") + " is QUEUED; only a RUNNING calibration can report progress"));
  ASSERT_TRUE(db_->StartCalibration("hand-1", "c1").get().ok());

  absl::StatusOr<bool> cancel =
      db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kAlignment, 0.2).get();
  ASSERT_TRUE(cancel.ok()) << cancel.status();
  EXPECT_FALSE(*cancel);
  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.stage, Stage::kAlignment);
  EXPECT_EQ(got.progress, 0.2);
  EXPECT_EQ(got.state, CalibrationState::kRunning);
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kSensorFit, 1.0).get().ok());
  EXPECT_EQ(Get("c1").progress, 1.0);

  // Malformed updates are refused before queuing and change nothing.
  for (double bad : {-0.01, 1.01, std::nan("")}) {
    absl::Status status =
        db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kPoses, bad).get().status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_THAT(status.message(), HasSubstr("progress of " + Name("c1")));
    EXPECT_THAT(status.message(), HasSubstr("must be in [0, 1]"));
  }
  EXPECT_EQ(Get("c1").stage, Stage::kSensorFit);
  EXPECT_EQ(db_->UpdateCalibrationProgress("hand-1", "c9", Stage::kPoses, 0.5).get().status(),
            absl::NotFoundError(Name("c9") + " not found"));

  ASSERT_TRUE(Finish("c1", CalibrationState::kCancelled).ok());
  EXPECT_EQ(
      db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kPoses, 0.5).get().status().code(),
      absl::StatusCode::kFailedPrecondition);
}

// The stage column holds the stage's name, as rows written before the enum
// do; text that names no stage makes the row corrupt, not some other stage.
TEST_F(CalibrationTest, StageColumnHoldsTheStageName) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kClockOffset, 0.3).get().ok());
  {
    RawDb raw(path_);
    EXPECT_EQ(raw.QueryText("SELECT stage FROM calibrations WHERE id = 'c1'"), "clock_offset");
    ASSERT_EQ(raw.Exec("UPDATE calibrations SET stage = 'poses' WHERE id = 'c1'"), SQLITE_OK);
  }
  EXPECT_EQ(Get("c1").stage, Stage::kPoses);
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("UPDATE calibrations SET stage = 'Poses' WHERE id = 'c1'"), SQLITE_OK);
  }
  EXPECT_EQ(db_->GetCalibration("hand-1", "c1").status(),
            absl::InternalError(Name("c1") + ": stored stage \"Poses\" is not a stage"));
}

TEST_F(CalibrationTest, SucceededStoresResultAndSummary) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kValidation, 0.9).get().ok());
  const int64_t start_time_us = Get("c1").start_time_us;
  // Large and binary, as a result with per-frame angles is.
  std::string result(3 << 20, '\0');
  for (size_t i = 0; i < result.size(); ++i) result[i] = static_cast<char>(i * 7);
  // Error fields mean nothing for SUCCEEDED and are not stored.
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 13, "ignored", result, "digest").ok());

  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.state, CalibrationState::kSucceeded);
  EXPECT_EQ(got.stage, Stage::kDone);
  EXPECT_EQ(got.progress, 1.0);
  EXPECT_GE(got.finish_time_us, start_time_us);
  EXPECT_EQ(got.error_code, 0);
  EXPECT_EQ(got.error_message, "");
  EXPECT_EQ(got.summary, "digest");
  absl::StatusOr<std::string> stored = db_->GetCalibrationResult("hand-1", "c1");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_TRUE(*stored == result);

  // Terminal: no second finish, no restart, no progress.
  EXPECT_EQ(Finish("c1", CalibrationState::kFailed, 2, "late"),
            absl::FailedPreconditionError(Name("c1") +
                                          " is SUCCEEDED; only a RUNNING calibration can finish"));
  EXPECT_EQ(db_->StartCalibration("hand-1", "c1").get().status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(Get("c1").state, CalibrationState::kSucceeded);
  EXPECT_TRUE(*db_->GetCalibrationResult("hand-1", "c1") == result);
}

TEST_F(CalibrationTest, EmptyResultIsStillAResult) {
  CreateRunning("c1");
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded).ok());
  absl::StatusOr<std::string> stored = db_->GetCalibrationResult("hand-1", "c1");
  ASSERT_TRUE(stored.ok()) << stored.status();
  EXPECT_EQ(*stored, "");
}

TEST_F(CalibrationTest, FailedStoresErrorAndKeepsStage) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kClockOffset, 0.4).get().ok());
  ASSERT_TRUE(Finish("c1", CalibrationState::kFailed, 9, "too few frames: 12", "ignored result",
                     "ignored summary")
                  .ok());
  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.state, CalibrationState::kFailed);
  EXPECT_EQ(got.error_code, 9);
  EXPECT_EQ(got.error_message, "too few frames: 12");
  EXPECT_EQ(got.stage, Stage::kClockOffset);  // where it failed
  EXPECT_EQ(got.progress, 0.4);
  EXPECT_GT(got.finish_time_us, 0);
  EXPECT_EQ(got.summary, "");
  EXPECT_EQ(db_->GetCalibrationResult("hand-1", "c1").status(),
            absl::NotFoundError(Name("c1") + " has no result: it is FAILED"));
}

TEST_F(CalibrationTest, FinishRefusals) {
  Create("c1");
  EXPECT_EQ(Finish("c1", CalibrationState::kSucceeded),
            absl::FailedPreconditionError(Name("c1") +
                                          " is QUEUED; only a RUNNING calibration can finish"));
  EXPECT_EQ(Get("c1").state, CalibrationState::kQueued);
  EXPECT_EQ(Finish("c9", CalibrationState::kCancelled),
            absl::NotFoundError(Name("c9") + " not found"));
  ASSERT_TRUE(db_->StartCalibration("hand-1", "c1").get().ok());
  // Checked before queuing, whatever the job's state.
  for (CalibrationState state :
       {CalibrationState::kQueued, CalibrationState::kRunning, static_cast<CalibrationState>(0)}) {
    absl::Status status = Finish("c1", state);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(status.message(), HasSubstr("must be SUCCEEDED, FAILED or CANCELLED"));
  }
  for (int code : {0, -1, 17}) {
    absl::Status status = Finish("c1", CalibrationState::kFailed, code, "why");
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << code;
    EXPECT_THAT(status.message(), HasSubstr("error_code of FAILED " + Name("c1")));
  }
  EXPECT_EQ(Get("c1").state, CalibrationState::kRunning);
}

// A failure after the state change rolls the state change back with it:
// SUCCEEDED is never visible without its result.
TEST_F(CalibrationTest, ResultWriteFailureLeavesJobRunning) {
  CreateRunning("c1");
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("CREATE TRIGGER fail_results BEFORE INSERT ON calibration_results "
                       "BEGIN SELECT RAISE(ABORT, 'injected result failure'); END"),
              SQLITE_OK);
  }
  absl::Status failed = Finish("c1", CalibrationState::kSucceeded, 0, "", "result", "digest");
  EXPECT_EQ(failed.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(failed.message(), HasSubstr("injected result failure"));
  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.state, CalibrationState::kRunning);
  EXPECT_EQ(got.finish_time_us, 0);
  EXPECT_EQ(got.summary, "");
  EXPECT_EQ(db_->GetCalibrationResult("hand-1", "c1").status().code(), absl::StatusCode::kNotFound);

  // The worker can retry once the fault is gone.
  {
    RawDb raw(path_);
    ASSERT_EQ(raw.Exec("DROP TRIGGER fail_results"), SQLITE_OK);
  }
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 0, "", "result", "digest").ok());
  EXPECT_EQ(Get("c1").state, CalibrationState::kSucceeded);
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "c1"), "result");
}

TEST_F(CalibrationTest, ResultOfUnfinishedOrMissingIsNotFound) {
  Create("c1");
  EXPECT_EQ(db_->GetCalibrationResult("hand-1", "c1").status(),
            absl::NotFoundError(Name("c1") + " has no result: it is QUEUED"));
  EXPECT_EQ(db_->GetCalibrationResult("hand-1", "c9").status(),
            absl::NotFoundError(Name("c9") + " not found"));
}

// --- Cancel ---------------------------------------------------------------------

TEST_F(CalibrationTest, CancelQueuedIsImmediate) {
  Create("c1");
  absl::StatusOr<CalibrationRow> cancelled = db_->CancelCalibration("hand-1", "c1").get();
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  EXPECT_EQ(cancelled->state, CalibrationState::kCancelled);
  EXPECT_TRUE(cancelled->cancel_requested);
  EXPECT_GT(cancelled->finish_time_us, 0);
  EXPECT_EQ(cancelled->attempts, 0);
  EXPECT_EQ(Get("c1").state, CalibrationState::kCancelled);
  // A worker that picked it from a stale queue view cannot start it.
  EXPECT_EQ(db_->StartCalibration("hand-1", "c1").get().status(),
            absl::FailedPreconditionError(Name("c1") +
                                          " is CANCELLED; only a QUEUED calibration can start"));
}

// A cancel queued just before a start wins, and the start is refused.
TEST_F(CalibrationTest, CancelBeforeStartWins) {
  Create("c1");
  auto cancel = db_->CancelCalibration("hand-1", "c1");
  auto start = db_->StartCalibration("hand-1", "c1");
  ASSERT_TRUE(cancel.get().ok());
  EXPECT_EQ(start.get().status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(Get("c1").state, CalibrationState::kCancelled);
}

TEST_F(CalibrationTest, CancelRunningIsRequestedThenFinishedByWorker) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kPoses, 0.3).get().ok());
  absl::StatusOr<CalibrationRow> requested = db_->CancelCalibration("hand-1", "c1").get();
  ASSERT_TRUE(requested.ok()) << requested.status();
  EXPECT_EQ(requested->state, CalibrationState::kRunning);
  EXPECT_TRUE(requested->cancel_requested);
  EXPECT_EQ(requested->finish_time_us, 0);
  EXPECT_EQ(requested->stage, Stage::kPoses);
  // Idempotent.
  absl::StatusOr<CalibrationRow> again = db_->CancelCalibration("hand-1", "c1").get();
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->state, CalibrationState::kRunning);
  EXPECT_TRUE(again->cancel_requested);

  // The worker learns it from its next progress update.
  absl::StatusOr<bool> cancel =
      db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kPoses, 0.35).get();
  ASSERT_TRUE(cancel.ok());
  EXPECT_TRUE(*cancel);
  ASSERT_TRUE(Finish("c1", CalibrationState::kCancelled).ok());
  CalibrationRow got = Get("c1");
  EXPECT_EQ(got.state, CalibrationState::kCancelled);
  EXPECT_EQ(got.stage, Stage::kPoses);
  EXPECT_EQ(got.progress, 0.35);
  EXPECT_GT(got.finish_time_us, 0);
  EXPECT_EQ(db_->GetCalibrationResult("hand-1", "c1").status().code(), absl::StatusCode::kNotFound);
}

// A worker that finished before noticing the request may still succeed.
TEST_F(CalibrationTest, CancelRequestedJobMayStillSucceed) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "c1").get().ok());
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 0, "", "result").ok());
  EXPECT_EQ(Get("c1").state, CalibrationState::kSucceeded);
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "c1"), "result");
}

TEST_F(CalibrationTest, CancelTerminalChangesNothing) {
  CreateRunning("ok");
  ASSERT_TRUE(Finish("ok", CalibrationState::kSucceeded, 0, "", "result").ok());
  CreateRunning("bad");
  ASSERT_TRUE(Finish("bad", CalibrationState::kFailed, 13, "internal").ok());
  Create("gone");
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "gone").get().ok());
  for (const char* id : {"ok", "bad", "gone"}) {
    CalibrationRow before = Get(id);
    absl::StatusOr<CalibrationRow> after = db_->CancelCalibration("hand-1", id).get();
    ASSERT_TRUE(after.ok()) << after.status();
    for (const CalibrationRow& row : {*after, Get(id)}) {
      EXPECT_EQ(row.state, before.state) << id;
      EXPECT_EQ(row.finish_time_us, before.finish_time_us) << id;
      EXPECT_EQ(row.cancel_requested, before.cancel_requested) << id;
      EXPECT_EQ(row.error_code, before.error_code) << id;
    }
  }
  EXPECT_FALSE(Get("ok").cancel_requested);
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "ok"), "result");
}

TEST_F(CalibrationTest, CancelMissingIsNotFound) {
  EXPECT_EQ(db_->CancelCalibration("hand-1", "c9").get().status(),
            absl::NotFoundError(Name("c9") + " not found"));
}

// --- Recovery -------------------------------------------------------------------

// The process dies with jobs RUNNING (here: the Database is closed without
// finishing them); at the next start, recovery re-queues or cancels them.
TEST_F(CalibrationTest, RequeueAfterRestart) {
  Create("queued");
  CreateRunning("running");
  ASSERT_TRUE(
      db_->UpdateCalibrationProgress("hand-1", "running", Stage::kRefinement, 0.7).get().ok());
  CreateRunning("cancelling");
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "cancelling").get().ok());
  CreateRunning("done");
  ASSERT_TRUE(Finish("done", CalibrationState::kSucceeded, 0, "", "result").ok());
  const CalibrationRow queued_before = Get("queued");
  const CalibrationRow done_before = Get("done");

  Reopen();
  // Nothing changes by itself at open: recovery is the caller's call.
  EXPECT_EQ(Get("running").state, CalibrationState::kRunning);
  EXPECT_EQ(Get("running").stage, Stage::kRefinement);
  absl::StatusOr<RecoveredCalibrations> recovered =
      db_->RequeueInterruptedCalibrations(kMaxAttempts).get();
  ASSERT_TRUE(recovered.ok()) << recovered.status();
  EXPECT_EQ(recovered->requeued, 1);
  EXPECT_EQ(recovered->cancelled, 1);
  EXPECT_EQ(recovered->failed, 0);

  CalibrationRow running = Get("running");
  EXPECT_EQ(running.state, CalibrationState::kQueued);
  EXPECT_EQ(running.stage, Stage::kQueued);
  EXPECT_EQ(running.progress, 0);
  EXPECT_EQ(running.start_time_us, 0);
  EXPECT_EQ(running.attempts, 1);
  EXPECT_FALSE(running.cancel_requested);
  CalibrationRow cancelling = Get("cancelling");
  EXPECT_EQ(cancelling.state, CalibrationState::kCancelled);
  EXPECT_GT(cancelling.finish_time_us, 0);
  EXPECT_EQ(Get("queued").state, queued_before.state);
  EXPECT_EQ(Get("queued").attempts, 0);
  EXPECT_EQ(Get("done").state, CalibrationState::kSucceeded);
  EXPECT_EQ(Get("done").finish_time_us, done_before.finish_time_us);
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "done"), "result");
  EXPECT_THAT(Ids(*db_->ListCalibrationsInState(CalibrationState::kQueued)),
              ElementsAre("hand-1/queued", "hand-1/running"));

  // The retry counts as a second attempt; a second recovery finds nothing.
  absl::StatusOr<CalibrationRow> restarted = db_->StartCalibration("hand-1", "running").get();
  ASSERT_TRUE(restarted.ok());
  EXPECT_EQ(restarted->attempts, 2);
  EXPECT_EQ(db_->RequeueInterruptedCalibrations(kMaxAttempts).get()->requeued, 1);
  EXPECT_EQ(db_->RequeueInterruptedCalibrations(kMaxAttempts).get()->requeued, 0);
}

// A job whose every start was interrupted (the process died under it each
// time) is re-run max_attempts times in all, then FAILED naming the count and
// the stage it was in; a job with fewer interruptions, and a job over the cap
// whose cancel was requested, are unaffected by the cap.
TEST_F(CalibrationTest, RequeueFailsAJobInterruptedMaxAttemptsTimes) {
  CreateRunning("poison");
  CreateRunning("other");
  for (int attempt = 1; attempt <= kMaxAttempts; ++attempt) {
    ASSERT_TRUE(
        db_->UpdateCalibrationProgress("hand-1", "poison", Stage::kLoopClosure, 0.5).get().ok());
    Reopen();
    absl::StatusOr<RecoveredCalibrations> recovered =
        db_->RequeueInterruptedCalibrations(kMaxAttempts).get();
    ASSERT_TRUE(recovered.ok()) << recovered.status();
    if (attempt < kMaxAttempts) {
      EXPECT_EQ(recovered->failed, 0) << "attempt " << attempt;
      EXPECT_EQ(Get("poison").state, CalibrationState::kQueued);
      ASSERT_TRUE(db_->StartCalibration("hand-1", "poison").get().ok());
      if (attempt == 1) {
        ASSERT_TRUE(db_->StartCalibration("hand-1", "other").get().ok());
      }
    } else {
      EXPECT_EQ(recovered->failed, 1);
      EXPECT_EQ(recovered->requeued, 0);  // "other" waits QUEUED after two interruptions
    }
  }
  const CalibrationRow poison = Get("poison");
  EXPECT_EQ(poison.state, CalibrationState::kFailed);
  EXPECT_EQ(poison.attempts, kMaxAttempts);
  EXPECT_EQ(poison.error_code, static_cast<int>(absl::StatusCode::kAborted));
  EXPECT_EQ(poison.error_message, "interrupted 3 times; last stage loop_closure");
  EXPECT_GT(poison.finish_time_us, 0);
  EXPECT_EQ(Get("other").state, CalibrationState::kQueued);
  EXPECT_EQ(Get("other").attempts, 2);

  // Over the cap but with a cancel requested: CANCELLED, as asked.
  CreateRunning("cancelled");
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "cancelled").get().ok());
  absl::StatusOr<RecoveredCalibrations> recovered = db_->RequeueInterruptedCalibrations(1).get();
  ASSERT_TRUE(recovered.ok());
  EXPECT_EQ(recovered->cancelled, 1);
  EXPECT_EQ(Get("cancelled").state, CalibrationState::kCancelled);

  EXPECT_EQ(db_->RequeueInterruptedCalibrations(0).get().status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A graceful shutdown hands the running job back: QUEUED as recovery would
// make it, but with its attempt given back, so planned restarts never reach
// the cap; a requested cancel is honoured; only a RUNNING job is released.
TEST_F(CalibrationTest, ReleaseGivesTheAttemptBack) {
  CreateRunning("c1");
  ASSERT_TRUE(db_->UpdateCalibrationProgress("hand-1", "c1", Stage::kAlignment, 0.3).get().ok());
  for (int restart = 0; restart < kMaxAttempts + 1; ++restart) {
    absl::StatusOr<CalibrationRow> released = db_->ReleaseCalibration("hand-1", "c1").get();
    ASSERT_TRUE(released.ok()) << released.status();
    EXPECT_EQ(released->state, CalibrationState::kQueued);
    EXPECT_EQ(released->stage, Stage::kQueued);
    EXPECT_EQ(released->attempts, 0);
    EXPECT_EQ(released->start_time_us, 0);
    ASSERT_TRUE(db_->StartCalibration("hand-1", "c1").get().ok());
  }
  Reopen();
  EXPECT_EQ(db_->RequeueInterruptedCalibrations(kMaxAttempts).get()->requeued, 1);
  EXPECT_EQ(Get("c1").attempts, 1);

  CreateRunning("c2");
  ASSERT_TRUE(db_->CancelCalibration("hand-1", "c2").get().ok());
  EXPECT_EQ(db_->ReleaseCalibration("hand-1", "c2").get()->state, CalibrationState::kCancelled);
  EXPECT_EQ(db_->ReleaseCalibration("hand-1", "c2").get().status().code(),
            absl::StatusCode::kFailedPrecondition);
}

// kill -9 while a job runs: its acknowledged state survives and recovery
// re-queues it.
TEST(CalibrationCrashTest, KillNineThenRequeue) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  int acks[2];
  ASSERT_EQ(pipe(acks), 0);
  pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(acks[0]);
    auto db = Database::Open({.path = path});
    if (!db.ok() || !(*db)->CreateRobot(Robot("hand-1")).get().ok() ||
        !(*db)->CreateCalibration(Calibration("hand-1", "c1")).get().ok() ||
        !(*db)->StartCalibration("hand-1", "c1").get().ok() ||
        !(*db)->UpdateCalibrationProgress("hand-1", "c1", Stage::kAlignment, 0.25).get().ok()) {
      _exit(2);
    }
    char ack = 1;
    if (write(acks[1], &ack, 1) != 1) _exit(3);
    pause();  // killed here, mid-job
    _exit(4);
  }
  close(acks[1]);
  char ack = 0;
  ASSERT_EQ(read(acks[0], &ack, 1), 1);
  close(acks[0]);
  kill(child, SIGKILL);
  int wait_status = 0;
  ASSERT_EQ(waitpid(child, &wait_status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(wait_status));

  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  ASSERT_TRUE(db.ok()) << db.status();
  absl::StatusOr<CalibrationRow> before = (*db)->GetCalibration("hand-1", "c1");
  ASSERT_TRUE(before.ok()) << before.status();
  EXPECT_EQ(before->state, CalibrationState::kRunning);
  EXPECT_EQ(before->stage, Stage::kAlignment);
  EXPECT_EQ((*db)->RequeueInterruptedCalibrations(kMaxAttempts).get()->requeued, 1);
  absl::StatusOr<CalibrationRow> after = (*db)->GetCalibration("hand-1", "c1");
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->state, CalibrationState::kQueued);
  EXPECT_EQ(after->attempts, 1);
}

// --- Robots and sessions ----------------------------------------------------------

TEST_F(CalibrationTest, DeleteRobotWithCalibrationsNeedsForce) {
  CreateRunning("c1");
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 0, "", "result").ok());
  Create("c2");
  EXPECT_EQ(
      db_->DeleteRobot("hand-1", /*force=*/false).get(),
      absl::FailedPreconditionError("robot \"hand-1\" has 2 calibrations; delete with force"));
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s1")).get().ok());
  EXPECT_EQ(db_->DeleteRobot("hand-1", /*force=*/false).get(),
            absl::FailedPreconditionError(
                "robot \"hand-1\" has 1 session and 2 calibrations; delete with force"));
  EXPECT_EQ(Get("c1").state, CalibrationState::kSucceeded);

  ASSERT_TRUE(db_->DeleteRobot("hand-1", /*force=*/true).get().ok());
  EXPECT_EQ(db_->GetCalibration("hand-1", "c1").status().code(), absl::StatusCode::kNotFound);
  {
    RawDb raw(path_);
    EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM calibrations"), "0");
    EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM calibration_results"), "0");
  }
  // Recreated under the same names, nothing of the old jobs is left.
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
  EXPECT_THAT(Ids(*db_->ListCalibrations("hand-1", "", 10, std::nullopt)), IsEmpty());
  CreateRunning("c1");
  EXPECT_EQ(Get("c1").attempts, 1);
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 0, "", "new result").ok());
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "c1"), "new result");
}

TEST_F(CalibrationTest, DeleteRobotLeavesOtherRobotsCalibrations) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  Create("c1");
  ASSERT_TRUE(db_->CreateCalibration(Calibration("hand-2", "c1")).get().ok());
  ASSERT_TRUE(db_->DeleteRobot("hand-1", /*force=*/true).get().ok());
  EXPECT_TRUE(db_->GetCalibration("hand-2", "c1").ok());
}

TEST_F(CalibrationTest, DeleteSessionKeepsCalibrations) {
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s1")).get().ok());
  ASSERT_TRUE(db_->AppendBatch(Batch(0)).get().ok());
  CreateRunning("c1");
  ASSERT_TRUE(Finish("c1", CalibrationState::kSucceeded, 0, "", "result").ok());
  Create("c2");
  ASSERT_TRUE(db_->DeleteSession("hand-1", "s1").get().ok());
  EXPECT_EQ(Get("c1").state, CalibrationState::kSucceeded);
  EXPECT_EQ(Get("c1").body, "calibration-body-c1");
  EXPECT_EQ(*db_->GetCalibrationResult("hand-1", "c1"), "result");
  EXPECT_EQ(Get("c2").state, CalibrationState::kQueued);
}

// --- Migration from version 1 -------------------------------------------------------

// A file written by the previous release (schema version 1, data written by
// the same ops that release used) opens, migrates, keeps its data and takes
// calibrations.
TEST(CalibrationMigrationTest, VersionOneFileMigratesAndKeepsData) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  int64_t robot_time_us = 0;
  {
    auto conn = internal::Connection::Open(path, internal::Connection::Mode::kReadWrite, 1000);
    ASSERT_TRUE(conn.ok()) << conn.status();
    ASSERT_TRUE((*conn)->Exec("PRAGMA journal_mode = WAL").ok());
    ASSERT_TRUE(internal::ApplyMigrations(**conn, internal::SchemaMigrations().first(1)).ok());
    ASSERT_EQ(*internal::SchemaVersion(**conn), 1);
    // The robot row as version 1 laid it out (today's InsertRobot also
    // writes model_sha256, which version 4 adds).
    const RobotRow robot = Robot("hand-1", "req-r");
    robot_time_us = 1'700'000'000'000'000;
    absl::StatusOr<internal::Statement> insert_robot = (*conn)->Prepare(
        "INSERT INTO robots (id, request_id, body, create_time_us) VALUES (?1, ?2, ?3, ?4)");
    ASSERT_TRUE(insert_robot.ok()) << insert_robot.status();
    insert_robot->BindText(1, robot.id)
        .BindText(2, robot.request_id)
        .BindBlob(3, robot.body)
        .Bind(4, robot_time_us);
    ASSERT_TRUE(insert_robot->Run().ok());
    // Sessions and their counters as version 1 wrote them (InsertSession
    // now reads the robot's version-4 column).
    for (const char* id : {"s1", "s2"}) {
      const SessionRow session = Session("hand-1", id);
      ASSERT_TRUE((*conn)
                      ->Exec(absl::StrCat("INSERT INTO sessions VALUES ('hand-1', '", id,
                                          "', '', x'", absl::BytesToHexString(session.body),
                                          "', 1, ", robot_time_us, ", 0)"))
                      .ok());
      ASSERT_TRUE((*conn)
                      ->Exec(absl::StrCat("INSERT INTO session_counters VALUES ('hand-1', '", id,
                                          "', 0, 0, 0, 0, NULL, NULL)"))
                      .ok());
    }
    // Batches as the version-1 writer laid them out (today's AppendBatch
    // writes a column version 1 does not have).
    for (int seq = 0; seq < 3; ++seq) {
      const BatchRow b = Batch(seq);
      absl::StatusOr<internal::Statement> insert = (*conn)->Prepare(
          "INSERT INTO batches VALUES ('hand-1', 's1', ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)");
      ASSERT_TRUE(insert.ok()) << insert.status();
      insert->Bind(1, b.seq)
          .Bind(2, int64_t{1000} + seq)
          .Bind(3, b.mocap_frames)
          .Bind(4, b.sensor_samples)
          .Bind(5, b.mocap_first_s)
          .Bind(6, b.mocap_last_s)
          .Bind(7, b.sensor_first_s)
          .Bind(8, b.sensor_last_s)
          .BindBlob(9, b.summary)
          .BindBlob(10, b.payload);
      ASSERT_TRUE(insert->Run().ok());
    }
    ASSERT_TRUE((*conn)
                    ->Exec("INSERT OR REPLACE INTO session_counters VALUES ('hand-1', 's1', 3, "
                           "30, 60, 0, 2.9, 2.95);")
                    .ok());
    ASSERT_TRUE(internal::SealSession(**conn, "hand-1", "s2").ok());
  }

  absl::StatusOr<std::unique_ptr<Database>> opened = Database::Open({.path = path});
  ASSERT_TRUE(opened.ok()) << opened.status();
  Database& db = **opened;
  {
    RawDb raw(path);
    EXPECT_EQ(raw.QueryText("PRAGMA user_version"),
              std::to_string(internal::LatestSchemaVersion()));
  }
  absl::StatusOr<RobotRow> robot = db.GetRobot("hand-1");
  ASSERT_TRUE(robot.ok()) << robot.status();
  EXPECT_EQ(robot->request_id, "req-r");
  EXPECT_EQ(robot->body, "robot-body-hand-1");
  EXPECT_EQ(robot->create_time_us, robot_time_us);
  EXPECT_EQ(db.GetSession("hand-1", "s1")->state, SessionState::kOpen);
  EXPECT_EQ(db.GetSession("hand-1", "s2")->state, SessionState::kSealed);
  absl::StatusOr<UploadStatusRow> status = db.GetUploadStatus("hand-1", "s1");
  ASSERT_TRUE(status.ok()) << status.status();
  EXPECT_EQ(status->next_seq, 3);
  EXPECT_EQ(status->mocap_frames, 30);
  int64_t seen = 0;
  ASSERT_TRUE(db.ReadBatches("hand-1", "s1", 0, [&](BatchRow& row) {
                  EXPECT_EQ(row.payload, Batch(seen).payload);
                  ++seen;
                  return true;
                }).ok());
  EXPECT_EQ(seen, 3);
  // Uploads continue, and the new tables work.
  EXPECT_TRUE(db.AppendBatch(Batch(3)).get().ok());
  ASSERT_TRUE(db.CreateCalibration(Calibration("hand-1", "c1")).get().ok());
  ASSERT_TRUE(db.StartCalibration("hand-1", "c1").get().ok());
  ASSERT_TRUE(db.FinishCalibration("hand-1", "c1", CalibrationState::kSucceeded, 0, "", "result")
                  .get()
                  .ok());
  EXPECT_EQ(*db.GetCalibrationResult("hand-1", "c1"), "result");
  EXPECT_EQ(db.DeleteRobot("hand-1", /*force=*/false).get().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace calib::storage
