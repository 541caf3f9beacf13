#include "storage/migrations.h"

#include <memory>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/database.h"
#include "storage/ops.h"
#include "storage/sqlite.h"
#include "storage/test_util.h"

namespace calib::storage::internal {
namespace {

using ::calib::storage::testing::RawDb;
using ::calib::storage::testing::ScratchDir;
using ::testing::HasSubstr;

std::unique_ptr<Connection> OpenConn(const std::string& path) {
  absl::StatusOr<std::unique_ptr<Connection>> conn =
      Connection::Open(path, Connection::Mode::kReadWrite, 1000);
  EXPECT_TRUE(conn.ok()) << conn.status();
  return conn.ok() ? *std::move(conn) : nullptr;
}

TEST(MigrationsTest, VersionsAreOneToN) {
  std::span<const Migration> migrations = SchemaMigrations();
  ASSERT_FALSE(migrations.empty());
  for (size_t i = 0; i < migrations.size(); ++i) {
    EXPECT_EQ(migrations[i].version, static_cast<int>(i) + 1);
    EXPECT_FALSE(migrations[i].name.empty());
  }
  EXPECT_EQ(LatestSchemaVersion(), static_cast<int>(migrations.size()));
}

TEST(MigrationsTest, FreshDatabaseGetsEveryTable) {
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations()).ok());
  EXPECT_EQ(*SchemaVersion(*conn), LatestSchemaVersion());

  RawDb raw(dir.File("db"));
  for (const char* table : {"robots", "sessions", "session_counters", "batches", "tokens",
                            "calibrations", "calibration_results", "calibrations_by_state",
                            "model_snapshots"}) {
    EXPECT_EQ(
        raw.QueryText(std::string("SELECT name FROM sqlite_master WHERE name = '") + table + "'"),
        table);
  }
}

TEST(MigrationsTest, SecondRunIsANoOpAndKeepsData) {
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations()).ok());
  ASSERT_TRUE(conn->Exec("INSERT INTO robots VALUES ('hand-1', '', x'00', 1, NULL)").ok());
  conn.reset();

  conn = OpenConn(dir.File("db"));
  ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations()).ok());
  EXPECT_EQ(*SchemaVersion(*conn), LatestSchemaVersion());
  RawDb raw(dir.File("db"));
  EXPECT_EQ(raw.QueryText("SELECT id FROM robots"), "hand-1");
}

// The released version-1 schema upgrades in place: data stays, the version-2
// tables appear and are usable, with their foreign keys to the old tables.
TEST(MigrationsTest, VersionOneUpgradesToLatest) {
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations().first(1)).ok());
  ASSERT_EQ(*SchemaVersion(*conn), 1);
  ASSERT_TRUE(conn->Exec("INSERT INTO robots VALUES ('hand-1', 'req', x'00', 1);"
                         "INSERT INTO sessions VALUES ('hand-1', 's1', '', x'01', 1, 2, 0);")
                  .ok());
  ASSERT_FALSE(conn->Exec("SELECT * FROM calibrations").ok());

  ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations()).ok());
  EXPECT_EQ(*SchemaVersion(*conn), LatestSchemaVersion());
  RawDb raw(dir.File("db"));
  EXPECT_EQ(raw.QueryText("SELECT request_id FROM robots WHERE id = 'hand-1'"), "req");
  EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM sessions"), "1");
  EXPECT_TRUE(conn->Exec("INSERT INTO calibrations VALUES ('hand-1', 'c1', '', x'', 3, 'done', "
                         "1, 1, 2, 3, 0, '', 1, 0, x'');"
                         "INSERT INTO calibration_results VALUES ('hand-1', 'c1', x'02');")
                  .ok());
  // A job needs its robot, and a result its job (foreign_keys is on).
  EXPECT_FALSE(conn->Exec("INSERT INTO calibrations VALUES ('hand-9', 'c1', '', x'', 1, "
                          "'queued', 0, 1, 0, 0, 0, '', 0, 0, x'')")
                   .ok());
  EXPECT_FALSE(conn->Exec("INSERT INTO calibration_results VALUES ('hand-1', 'c9', x'')").ok());
  // Deleting the robot cascades through the job to its result.
  ASSERT_TRUE(conn->Exec("DELETE FROM robots WHERE id = 'hand-1'").ok());
  EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM calibration_results"), "0");
}

// The version-2 hash, pinned: rows stored with it must stay comparable.
TEST(MigrationsTest, LegacyContentHashIsStable) {
  EXPECT_EQ(LegacyContentHash("abc"), 0xe16801510db89efeULL);
  EXPECT_EQ(LegacyContentHash("payload-hand-1-s1-0"), 0x5b14d5443ce8820eULL);
}

// A database written by the version-2 schema (64-bit content hashes) opens
// at version 3: its batches read back, a re-sent old batch is still a
// duplicate by its old hash, other content is still a clash, and new batches
// get a SHA-256.
TEST(MigrationsTest, VersionTwoBatchesKeepTheirHashes) {
  ScratchDir dir;
  const std::string path = dir.File("db");
  const std::string old_payload = "payload-hand-1-s1-0";
  {
    std::unique_ptr<Connection> conn = OpenConn(path);
    ASSERT_TRUE(ApplyMigrations(*conn, SchemaMigrations().first(2)).ok());
    ASSERT_TRUE(conn->Exec("INSERT INTO robots VALUES ('hand-1', '', x'00', 1);"
                           "INSERT INTO sessions VALUES ('hand-1', 's1', '', x'01', 1, 2, 0);"
                           "INSERT INTO session_counters VALUES ('hand-1', 's1', 1, 10, 20, 30, "
                           "0.9, 0.95);")
                    .ok());
    // As the version-2 writer stored it: the hash as a signed 64-bit integer.
    absl::StatusOr<Statement> insert = conn->Prepare(
        "INSERT INTO batches VALUES ('hand-1', 's1', 0, ?1, 10, 20, 0, 0.9, 0, 0.95, "
        "x'73', ?2)");
    ASSERT_TRUE(insert.ok());
    insert->Bind(1, static_cast<int64_t>(LegacyContentHash(old_payload))).BindBlob(2, old_payload);
    ASSERT_TRUE(insert->Run().ok());
  }
  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  ASSERT_TRUE(db.ok()) << db.status();
  {
    RawDb raw(path);
    EXPECT_EQ(raw.QueryText("PRAGMA user_version"), std::to_string(LatestSchemaVersion()));
  }

  BatchRow resent = ::calib::storage::testing::Batch(0);
  ASSERT_EQ(resent.payload, old_payload);
  resent.content_hash = std::string(32, '\x5a');  // a SHA-256 the old row cannot know
  absl::StatusOr<AppendResult> duplicate = (*db)->AppendBatch(resent).get();
  ASSERT_TRUE(duplicate.ok()) << duplicate.status();
  EXPECT_TRUE(duplicate->duplicate);

  BatchRow clash = resent;
  clash.payload = "other content";
  absl::Status status = (*db)->AppendBatch(clash).get().status();
  EXPECT_EQ(status.code(), absl::StatusCode::kAlreadyExists) << status;
  EXPECT_THAT(status.message(), HasSubstr("fnv64 5b14d5443ce8820e"));

  BatchRow next = ::calib::storage::testing::Batch(1);
  next.content_hash = std::string(32, '\x11');
  ASSERT_TRUE((*db)->AppendBatch(next).get().ok());
  clash = next;
  clash.content_hash = std::string(32, '\x22');
  status = (*db)->AppendBatch(clash).get().status();
  EXPECT_EQ(status.code(), absl::StatusCode::kAlreadyExists) << status;
  EXPECT_THAT(status.message(), HasSubstr("sha256 1111111111111111..., got 2222222222222222..."));

  std::vector<std::string> hashes;
  ASSERT_TRUE((*db)->ReadBatches("hand-1", "s1", 0, [&](BatchRow& row) {
                     hashes.push_back(row.content_hash);
                     return true;
                   }).ok());
  ASSERT_EQ(hashes.size(), 2u);
  EXPECT_EQ(hashes[0], std::string("\x5b\x14\xd5\x44\x3c\xe8\x82\x0e", 8));
  EXPECT_EQ(hashes[1], std::string(32, '\x11'));
}

TEST(MigrationsTest, AppliesOnlyNewerMigrations) {
  constexpr Migration kV1[] = {{1, "a", "CREATE TABLE a(x);"}};
  constexpr Migration kV2[] = {{1, "a", "CREATE TABLE a(x);"}, {2, "b", "CREATE TABLE b(y);"}};
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  ASSERT_TRUE(ApplyMigrations(*conn, kV1).ok());
  EXPECT_EQ(*SchemaVersion(*conn), 1);
  // Re-running "CREATE TABLE a" would fail, so success shows v1 was skipped.
  ASSERT_TRUE(ApplyMigrations(*conn, kV2).ok());
  EXPECT_EQ(*SchemaVersion(*conn), 2);
}

TEST(MigrationsTest, FailedMigrationRollsBackOnlyItself) {
  constexpr Migration kBroken[] = {
      {1, "create a", "CREATE TABLE a(x);"},
      {2, "create b then fail", "CREATE TABLE b(y); INSERT INTO no_such_table VALUES (1);"},
  };
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  absl::Status status = ApplyMigrations(*conn, kBroken);
  EXPECT_THAT(status.message(), HasSubstr("migration 2 (create b then fail)"));
  EXPECT_THAT(status.message(), HasSubstr("no_such_table"));
  EXPECT_THAT(status.message(), HasSubstr(dir.File("db")));
  EXPECT_EQ(*SchemaVersion(*conn), 1);
  EXPECT_FALSE(conn->in_transaction());
  RawDb raw(dir.File("db"));
  EXPECT_EQ(raw.QueryText("SELECT name FROM sqlite_master WHERE name = 'a'"), "a");
  EXPECT_EQ(raw.QueryText("SELECT name FROM sqlite_master WHERE name = 'b'"), "");
}

TEST(MigrationsTest, FutureVersionIsRefused) {
  ScratchDir dir;
  std::unique_ptr<Connection> conn = OpenConn(dir.File("db"));
  const int future = LatestSchemaVersion() + 1;
  ASSERT_TRUE(conn->Exec("PRAGMA user_version = " + std::to_string(future)).ok());
  absl::Status status = ApplyMigrations(*conn, SchemaMigrations());
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("schema version " + std::to_string(future)));
  EXPECT_THAT(status.message(), HasSubstr("newer"));
  EXPECT_EQ(*SchemaVersion(*conn), future);  // untouched
}

// Database::Open migrates once; a second Open finds the same version.
TEST(MigrationsTest, DatabaseOpenTwiceKeepsVersion) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  for (int i = 0; i < 2; ++i) {
    absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
    ASSERT_TRUE(db.ok()) << db.status();
    db->reset();
    RawDb raw(path);
    EXPECT_EQ(raw.QueryText("PRAGMA user_version"), std::to_string(LatestSchemaVersion()));
    EXPECT_EQ(raw.QueryText("PRAGMA journal_mode"), "wal");
  }
}

TEST(MigrationsTest, DatabaseOpenRefusesFutureVersion) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  {
    RawDb raw(path);
    ASSERT_EQ(raw.Exec("PRAGMA user_version = 999"), SQLITE_OK);
  }
  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(db.status().message(), HasSubstr(path));
  EXPECT_THAT(db.status().message(), HasSubstr("schema version 999"));
  // Refused before anything changed: still not in WAL mode.
  RawDb raw(path);
  EXPECT_EQ(raw.QueryText("PRAGMA journal_mode"), "delete");
}

}  // namespace
}  // namespace calib::storage::internal
