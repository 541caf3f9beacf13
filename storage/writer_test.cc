#include "storage/writer.h"

#include <future>
#include <memory>
#include <string>
#include <vector>

#include "absl/synchronization/notification.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/migrations.h"
#include "storage/ops.h"
#include "storage/test_util.h"

namespace calib::storage::internal {
namespace {

using ::calib::storage::testing::RawDb;
using ::calib::storage::testing::ScratchDir;
using ::testing::HasSubstr;

class WriterTest : public ::testing::Test {
 protected:
  // A writer over a fresh file holding table t(x UNIQUE) and a deferred
  // foreign key (child -> parent) for provoking COMMIT failures.
  std::unique_ptr<Writer> MakeWriter(Writer::Limits limits = {}, int busy_timeout_ms = 1000) {
    absl::StatusOr<std::unique_ptr<Connection>> conn =
        Connection::Open(path_, Connection::Mode::kReadWrite, busy_timeout_ms);
    EXPECT_TRUE(conn.ok()) << conn.status();
    EXPECT_TRUE((*conn)->Exec("PRAGMA journal_mode = WAL").ok());
    EXPECT_TRUE((*conn)
                    ->Exec("CREATE TABLE IF NOT EXISTS t(x INTEGER UNIQUE);"
                           "CREATE TABLE IF NOT EXISTS parent(id INTEGER PRIMARY KEY);"
                           "CREATE TABLE IF NOT EXISTS child(p INTEGER REFERENCES parent(id) "
                           "DEFERRABLE INITIALLY DEFERRED);")
                    .ok());
    return std::make_unique<Writer>(*std::move(conn), limits);
  }

  // An op inserting x into t.
  static auto Insert(int64_t x) {
    return [x](Connection& conn) -> absl::Status {
      CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare("INSERT INTO t VALUES (?1)"));
      stmt.Bind(1, x);
      return stmt.Run();
    };
  }

  // Rows of t, read through a separate connection (so: committed rows).
  std::string Rows() {
    RawDb raw(path_);
    return raw.QueryText("SELECT group_concat(x, ',') FROM (SELECT x FROM t ORDER BY x)");
  }

  // Queues an op that blocks the writer inside its transaction until
  // `release` is notified; returns once the writer is blocked, so every op
  // queued afterwards lands in later transactions.
  void BlockWriter(Writer& writer, absl::Notification& release) {
    auto started = std::make_shared<absl::Notification>();
    blocker_ = writer.Submit(0, [started, &release](Connection&) {
      started->Notify();
      release.WaitForNotification();
      return absl::OkStatus();
    });
    started->WaitForNotification();
  }

  ScratchDir dir_;
  std::string path_ = dir_.File("writer.db");
  std::future<absl::Status> blocker_;
};

TEST_F(WriterTest, CoalescesEverythingQueuedIntoOneTransaction) {
  std::unique_ptr<Writer> writer = MakeWriter();
  absl::Notification release;
  BlockWriter(*writer, release);
  std::vector<std::future<absl::Status>> results;
  for (int x = 1; x <= 5; ++x) results.push_back(writer->Submit(0, Insert(x)));
  release.Notify();
  writer->Flush();
  for (auto& result : results) EXPECT_TRUE(result.get().ok());
  EXPECT_EQ(writer->stats().transactions, 2);  // the blocker's, then all five
  EXPECT_EQ(writer->stats().ops, 6);
  EXPECT_EQ(Rows(), "1,2,3,4,5");
}

TEST_F(WriterTest, RespectsOpLimit) {
  std::unique_ptr<Writer> writer = MakeWriter({.max_ops = 2});
  absl::Notification release;
  BlockWriter(*writer, release);
  for (int x = 1; x <= 5; ++x) (void)writer->Submit(0, Insert(x));
  release.Notify();
  writer->Flush();
  EXPECT_EQ(writer->stats().transactions, 1 + 3);  // {blocker}, {1,2}, {3,4}, {5}
}

TEST_F(WriterTest, RespectsByteLimit) {
  std::unique_ptr<Writer> writer = MakeWriter({.max_bytes = 25});
  absl::Notification release;
  BlockWriter(*writer, release);
  for (int x = 1; x <= 5; ++x) (void)writer->Submit(10, Insert(x));
  release.Notify();
  writer->Flush();
  // 10 + 10 + 10 crosses 25 with the third op, which still joins.
  EXPECT_EQ(writer->stats().transactions, 1 + 2);  // {blocker}, {1,2,3}, {4,5}
  EXPECT_EQ(Rows(), "1,2,3,4,5");
}

TEST_F(WriterTest, FailingOpRollsBackOnlyItself) {
  std::unique_ptr<Writer> writer = MakeWriter();
  absl::Notification release;
  BlockWriter(*writer, release);
  auto ok1 = writer->Submit(0, Insert(1));
  // Inserts a row, then fails: the savepoint must undo its insert.
  auto failing = writer->Submit(0, [](Connection& conn) -> absl::Status {
    CALIB_STORAGE_RETURN_IF_ERROR(Insert(2)(conn));
    return absl::InvalidArgumentError("op 2 says no");
  });
  auto clash = writer->Submit(0, Insert(1));  // UNIQUE violation
  auto ok3 = writer->Submit(0, Insert(3));
  release.Notify();
  EXPECT_TRUE(ok1.get().ok());
  EXPECT_EQ(failing.get(), absl::InvalidArgumentError("op 2 says no"));
  absl::Status clash_status = clash.get();
  EXPECT_EQ(clash_status.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(clash_status.message(), HasSubstr("UNIQUE"));
  EXPECT_TRUE(ok3.get().ok());
  EXPECT_EQ(writer->stats().transactions, 2);
  EXPECT_EQ(Rows(), "1,3");
}

TEST_F(WriterTest, CommitFailureFailsEveryOpInTheTransaction) {
  std::unique_ptr<Writer> writer = MakeWriter();
  absl::Notification release;
  BlockWriter(*writer, release);
  auto good = writer->Submit(0, Insert(1));
  // A deferred foreign key is only checked at COMMIT, which then fails.
  auto orphan = writer->Submit(
      0, [](Connection& conn) { return conn.Exec("INSERT INTO child VALUES (42)"); });
  release.Notify();
  absl::Status good_status = good.get();
  EXPECT_THAT(good_status.message(), HasSubstr("FOREIGN KEY"));
  EXPECT_THAT(good_status.message(), HasSubstr("COMMIT"));
  EXPECT_EQ(orphan.get(), good_status);
  EXPECT_EQ(Rows(), "");
  // The writer carries on with the next transaction.
  EXPECT_TRUE(writer->Submit(0, Insert(7)).get().ok());
  EXPECT_EQ(Rows(), "7");
}

TEST_F(WriterTest, TypedResultsAndVisibilityAfterResolve) {
  std::unique_ptr<Writer> writer = MakeWriter();
  std::future<absl::StatusOr<int>> result =
      writer->Submit(0, [](Connection& conn) -> absl::StatusOr<int> {
        CALIB_STORAGE_RETURN_IF_ERROR(Insert(5)(conn));
        return 55;
      });
  ASSERT_TRUE(result.get().ok());
  // Resolved means committed: another connection sees the row.
  EXPECT_EQ(Rows(), "5");
}

TEST_F(WriterTest, ShutdownDrainsThenRefuses) {
  std::unique_ptr<Writer> writer = MakeWriter();
  absl::Notification release;
  BlockWriter(*writer, release);
  std::vector<std::future<absl::Status>> results;
  for (int x = 1; x <= 3; ++x) results.push_back(writer->Submit(0, Insert(x)));
  release.Notify();
  writer->Shutdown();
  for (auto& result : results) EXPECT_TRUE(result.get().ok());
  absl::Status late = writer->Submit(0, Insert(9)).get();
  EXPECT_EQ(late.code(), absl::StatusCode::kUnavailable);
  writer.reset();
  EXPECT_EQ(Rows(), "1,2,3");
}

TEST_F(WriterTest, ExternalWriteLockFailsOpsWithUnavailable) {
  std::unique_ptr<Writer> writer = MakeWriter({}, /*busy_timeout_ms=*/0);
  RawDb other(path_);
  ASSERT_EQ(other.Exec("BEGIN IMMEDIATE"), SQLITE_OK);
  absl::Status busy = writer->Submit(0, Insert(1)).get();
  EXPECT_EQ(busy.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(busy.message(), HasSubstr("locked"));
  ASSERT_EQ(other.Exec("COMMIT"), SQLITE_OK);
  EXPECT_TRUE(writer->Submit(0, Insert(2)).get().ok());
  EXPECT_EQ(Rows(), "2");
}

// The real AppendBatch op: a rejected batch in the middle of a coalesced
// transaction stores nothing and leaves its neighbours intact.
TEST_F(WriterTest, RejectedAppendInCoalescedTransactionLeavesOthersIntact) {
  absl::StatusOr<std::unique_ptr<Connection>> conn =
      Connection::Open(path_, Connection::Mode::kReadWrite, 1000);
  ASSERT_TRUE(conn.ok());
  ASSERT_TRUE((*conn)->Exec("PRAGMA journal_mode = WAL").ok());
  ASSERT_TRUE(ApplyMigrations(**conn, SchemaMigrations()).ok());
  RobotRow robot;
  robot.id = "hand-1";
  ASSERT_TRUE(InsertRobot(**conn, robot).ok());
  SessionRow session;
  session.robot_id = "hand-1";
  session.id = "s1";
  ASSERT_TRUE(InsertSession(**conn, session).ok());
  Writer writer(*std::move(conn), {});

  auto batch = [](int64_t seq, int64_t hash, double t0) {
    BatchRow row;
    row.robot_id = "hand-1";
    row.session_id = "s1";
    row.seq = seq;
    row.payload = "p" + std::to_string(seq);
    row.content_hash = ::calib::storage::testing::TestHash(hash);
    row.mocap_frames = 1;
    row.mocap_first_s = t0;
    row.mocap_last_s = t0 + 0.5;
    return row;
  };
  auto append = [&](BatchRow row) {
    return writer.Submit(0, [row](Connection& c) { return AppendBatch(c, row); });
  };
  absl::Notification release;
  BlockWriter(writer, release);
  auto b0 = append(batch(0, 100, 0));
  auto clash = append(batch(0, 999, 0));
  auto b1 = append(batch(1, 101, 1));
  auto backwards = append(batch(2, 102, 1.2));  // before batch 1's 1.5
  auto b2 = append(batch(2, 102, 2));
  release.Notify();
  EXPECT_TRUE(b0.get().ok());
  EXPECT_EQ(clash.get().status().code(), absl::StatusCode::kAlreadyExists);
  EXPECT_TRUE(b1.get().ok());
  EXPECT_EQ(backwards.get().status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<AppendResult> last = b2.get();
  ASSERT_TRUE(last.ok()) << last.status();
  EXPECT_EQ(last->mocap_frames, 3);
  EXPECT_EQ(writer.stats().transactions, 2);
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryText("SELECT group_concat(CAST(content_sha256 AS INTEGER), ',') FROM "
                          "(SELECT content_sha256 FROM batches ORDER BY seq)"),
            "100,101,102");
  EXPECT_EQ(raw.QueryText("SELECT next_seq FROM session_counters"), "3");
}

}  // namespace
}  // namespace calib::storage::internal
