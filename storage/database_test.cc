// Database: options, robots, sessions, tokens, durability and concurrency.
// Batch uploads are in batch_ops_test.cc.
#include "storage/database.h"

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "storage/migrations.h"
#include "storage/test_util.h"

namespace calib::storage {
namespace {

using ::calib::storage::testing::Batch;
using ::calib::storage::testing::DatabaseTestBase;
using ::calib::storage::testing::RawDb;
using ::calib::storage::testing::Robot;
using ::calib::storage::testing::ScratchDir;
using ::calib::storage::testing::Session;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

std::vector<std::string> Ids(const std::vector<RobotRow>& rows) {
  std::vector<std::string> ids;
  for (const RobotRow& row : rows) ids.push_back(row.id);
  return ids;
}

std::vector<std::string> Ids(const std::vector<SessionRow>& rows) {
  std::vector<std::string> ids;
  for (const SessionRow& row : rows) ids.push_back(row.id);
  return ids;
}

// --- Options and Open -------------------------------------------------------

TEST(OptionsTest, ValidateNamesFieldValueAndRule) {
  EXPECT_TRUE(Options{.path = "x.db"}.Validate().ok());
  auto message = [](Options options) {
    absl::Status status = options.Validate();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    return std::string(status.message());
  };
  EXPECT_EQ(message({.path = "x.db", .reader_connections = 0}),
            "reader_connections is 0; must be >= 1");
  EXPECT_EQ(message({.path = "x.db", .max_coalesced_writes = -2}),
            "max_coalesced_writes is -2; must be >= 1");
  EXPECT_EQ(message({.path = "x.db", .max_coalesced_bytes = 0}),
            "max_coalesced_bytes is 0; must be >= 1");
  EXPECT_EQ(message({.path = "x.db", .busy_timeout_ms = -1}),
            "busy_timeout_ms is -1; must be >= 0");
  EXPECT_THAT(message({.path = ""}), HasSubstr("path is empty"));
  EXPECT_THAT(message({.path = ":memory:"}), HasSubstr("must be a file"));
}

TEST(OpenTest, RejectsBadOptions) {
  absl::StatusOr<std::unique_ptr<Database>> db =
      Database::Open({.path = "x.db", .reader_connections = 0});
  EXPECT_EQ(db.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(OpenTest, UnopenablePathIsUnavailableAndNamed) {
  ScratchDir dir;
  const std::string path = dir.File("no/such/dir/calib.db");
  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  EXPECT_EQ(db.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(db.status().message(), HasSubstr(path));
}

TEST(OpenTest, NonDatabaseFileIsRefusedByPath) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  std::FILE* file = std::fopen(path.c_str(), "w");
  ASSERT_NE(file, nullptr);
  std::fputs("this is not an SQLite database, just text long enough to hold a header", file);
  std::fclose(file);
  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  EXPECT_EQ(db.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(db.status().message(), HasSubstr(path));
  EXPECT_THAT(db.status().message(), HasSubstr("not a database"));
}

TEST(OpenTest, FileIsWalWithFullSchema) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  ASSERT_TRUE(db.ok()) << db.status();
  RawDb raw(path);
  EXPECT_EQ(raw.QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(raw.QueryText("PRAGMA page_size"), "16384");
  EXPECT_EQ(raw.QueryText("PRAGMA user_version"), std::to_string(internal::LatestSchemaVersion()));
}

mode_t ModeOf(const std::string& path) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return 07777;  // missing: matches no mode
  return st.st_mode & 0777;
}

// The file holds token hashes and all data: 0600, and so are the -wal and
// -shm files SQLite makes beside it, whatever the umask lets through.
TEST(OpenTest, DatabaseWalAndShmFilesAreOwnerOnly) {
  const mode_t old_umask = ::umask(022);
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  {
    absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
    ASSERT_TRUE(db.ok()) << db.status();
    ASSERT_TRUE((*db)->CreateRobot(Robot("hand-1")).get().ok());
    EXPECT_EQ(ModeOf(path), 0600u);
    EXPECT_EQ(ModeOf(path + "-wal"), 0600u);
    EXPECT_EQ(ModeOf(path + "-shm"), 0600u);
  }
  // Files an older build left readable are tightened at the next open.
  ASSERT_EQ(::chmod(path.c_str(), 0644), 0);
  {
    absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
    ASSERT_TRUE(db.ok()) << db.status();
    EXPECT_EQ(ModeOf(path), 0600u);
    EXPECT_EQ(ModeOf(path + "-wal"), 0600u);
  }
  ::umask(old_umask);
}

// --- Robots -----------------------------------------------------------------

class RobotTest : public DatabaseTestBase {};

TEST_F(RobotTest, CreateThenGet) {
  absl::StatusOr<RobotRow> created = db_->CreateRobot(Robot("hand-1", "req-1")).get();
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_EQ(created->id, "hand-1");
  EXPECT_EQ(created->request_id, "req-1");
  EXPECT_EQ(created->body, "robot-body-hand-1");
  EXPECT_GT(created->create_time_us, 0);

  absl::StatusOr<RobotRow> got = db_->GetRobot("hand-1");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->id, created->id);
  EXPECT_EQ(got->request_id, created->request_id);
  EXPECT_EQ(got->body, created->body);
  EXPECT_EQ(got->create_time_us, created->create_time_us);
}

TEST_F(RobotTest, BinaryBodyRoundTrips) {
  RobotRow row = Robot("hand-1");
  row.body = std::string("\0\xff\x01zero\0", 8);
  ASSERT_TRUE(db_->CreateRobot(row).get().ok());
  EXPECT_EQ(db_->GetRobot("hand-1")->body, row.body);
}

// Snapshots are stored once per hash, shared by the robots naming it, and go
// with the last of them.
TEST_F(RobotTest, ModelSnapshotsAreSharedAndGoWithTheLastRobot) {
  const std::string hash(64, 'a');
  for (const char* id : {"hand-1", "hand-2"}) {
    RobotRow row = Robot(id);
    row.model_sha256 = hash;
    row.model_snapshot = std::string("snap\0shot", 9);
    absl::StatusOr<RobotRow> created = db_->CreateRobot(row).get();
    ASSERT_TRUE(created.ok()) << created.status();
    EXPECT_TRUE(created->model_snapshot.empty());
  }
  ASSERT_TRUE(db_->CreateRobot(Robot("legacy")).get().ok());
  EXPECT_EQ(db_->GetRobot("hand-2")->model_sha256, hash);
  EXPECT_EQ(db_->GetRobot("legacy")->model_sha256, "");
  EXPECT_EQ(*db_->GetModelSnapshot(hash), std::string("snap\0shot", 9));
  ASSERT_TRUE(db_->DeleteRobot("hand-1", false).get().ok());
  EXPECT_TRUE(db_->GetModelSnapshot(hash).ok()) << "hand-2 still uses it";
  ASSERT_TRUE(db_->DeleteRobot("hand-2", false).get().ok());
  EXPECT_EQ(db_->GetModelSnapshot(hash).status().code(), absl::StatusCode::kNotFound);
  RobotRow half = Robot("half");
  half.model_sha256 = hash;
  EXPECT_EQ(db_->CreateRobot(half).get().status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RobotTest, RetryWithSameRequestIdReturnsStoredRow) {
  absl::StatusOr<RobotRow> first = db_->CreateRobot(Robot("hand-1", "req-1")).get();
  ASSERT_TRUE(first.ok());
  RobotRow retry = Robot("hand-1", "req-1");
  retry.body = "different body";
  absl::StatusOr<RobotRow> second = db_->CreateRobot(retry).get();
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->body, first->body);
  EXPECT_EQ(second->create_time_us, first->create_time_us);
}

TEST_F(RobotTest, TakenIdIsAlreadyExists) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-1", "req-1")).get().ok());
  absl::Status other_request = db_->CreateRobot(Robot("hand-1", "req-2")).get().status();
  EXPECT_EQ(other_request, absl::AlreadyExistsError("robot \"hand-1\" already exists"));
  // An empty request_id never matches, not even another empty one.
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  EXPECT_EQ(db_->CreateRobot(Robot("hand-2")).get().status().code(),
            absl::StatusCode::kAlreadyExists);
}

TEST_F(RobotTest, EmptyIdIsInvalid) {
  EXPECT_EQ(db_->CreateRobot(Robot("")).get().status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RobotTest, MissingIsNotFoundByName) {
  EXPECT_EQ(db_->GetRobot("nope").status(), absl::NotFoundError("robot \"nope\" not found"));
}

TEST_F(RobotTest, ListPagesInIdOrder) {
  for (const char* id : {"c", "a", "e", "b", "d"}) {
    ASSERT_TRUE(db_->CreateRobot(Robot(id)).get().ok());
  }
  EXPECT_THAT(Ids(*db_->ListRobots("", 2)), ElementsAre("a", "b"));
  EXPECT_THAT(Ids(*db_->ListRobots("b", 2)), ElementsAre("c", "d"));
  EXPECT_THAT(Ids(*db_->ListRobots("d", 2)), ElementsAre("e"));
  EXPECT_THAT(Ids(*db_->ListRobots("e", 2)), ElementsAre());
  EXPECT_THAT(Ids(*db_->ListRobots("", 100)), ElementsAre("a", "b", "c", "d", "e"));
  EXPECT_THAT(Ids(*db_->ListRobots("", 0)), ElementsAre());
  EXPECT_EQ(db_->ListRobots("", -1).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(RobotTest, DeleteWithoutSessions) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
  EXPECT_TRUE(db_->DeleteRobot("hand-1", /*force=*/false).get().ok());
  EXPECT_EQ(db_->GetRobot("hand-1").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(db_->DeleteRobot("hand-1", false).get(),
            absl::NotFoundError("robot \"hand-1\" not found"));
}

TEST_F(RobotTest, DeleteWithSessionsNeedsForce) {
  CreateHandAndSession();
  ASSERT_TRUE(db_->AppendBatch(Batch(0)).get().ok());
  absl::Status refused = db_->DeleteRobot("hand-1", /*force=*/false).get();
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(refused.message(), HasSubstr("robot \"hand-1\" has 1 session"));
  EXPECT_TRUE(db_->GetSession("hand-1", "s1").ok());

  ASSERT_TRUE(db_->DeleteRobot("hand-1", /*force=*/true).get().ok());
  EXPECT_EQ(db_->GetSession("hand-1", "s1").status().code(), absl::StatusCode::kNotFound);
  // Recreated under the same names, nothing of the old session is left.
  CreateHandAndSession();
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 0);
  EXPECT_TRUE(db_->BatchSummaries("hand-1", "s1")->empty());
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM batches"), "0");
}

// --- Sessions ---------------------------------------------------------------

class SessionTest : public DatabaseTestBase {
 protected:
  void SetUp() override {
    DatabaseTestBase::SetUp();
    ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
  }
};

TEST_F(SessionTest, CreateThenGet) {
  SessionRow row = Session("hand-1", "s1", "req-1");
  row.state = SessionState::kSealed;  // ignored: sessions are born open
  row.seal_time_us = 5;
  absl::StatusOr<SessionRow> created = db_->CreateSession(row).get();
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_EQ(created->state, SessionState::kOpen);
  EXPECT_GT(created->create_time_us, 0);
  EXPECT_EQ(created->seal_time_us, 0);

  absl::StatusOr<SessionRow> got = db_->GetSession("hand-1", "s1");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->robot_id, "hand-1");
  EXPECT_EQ(got->id, "s1");
  EXPECT_EQ(got->request_id, "req-1");
  EXPECT_EQ(got->body, "session-body-s1");
  EXPECT_EQ(got->state, SessionState::kOpen);
  EXPECT_EQ(got->create_time_us, created->create_time_us);
}

TEST_F(SessionTest, MissingRobotIsNotFound) {
  EXPECT_EQ(db_->CreateSession(Session("hand-9", "s1")).get().status(),
            absl::NotFoundError("robot \"hand-9\" not found"));
}

TEST_F(SessionTest, MissingSessionIsNotFoundByName) {
  EXPECT_EQ(db_->GetSession("hand-1", "s1").status(),
            absl::NotFoundError("session \"robots/hand-1/sessions/s1\" not found"));
}

TEST_F(SessionTest, RetryAndAlreadyExists) {
  absl::StatusOr<SessionRow> first = db_->CreateSession(Session("hand-1", "s1", "req-1")).get();
  ASSERT_TRUE(first.ok());
  absl::StatusOr<SessionRow> retry = db_->CreateSession(Session("hand-1", "s1", "req-1")).get();
  ASSERT_TRUE(retry.ok()) << retry.status();
  EXPECT_EQ(retry->create_time_us, first->create_time_us);
  EXPECT_EQ(db_->CreateSession(Session("hand-1", "s1", "req-2")).get().status(),
            absl::AlreadyExistsError("session \"robots/hand-1/sessions/s1\" already exists"));
  // Session ids are scoped to their robot.
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  EXPECT_TRUE(db_->CreateSession(Session("hand-2", "s1", "req-1")).get().ok());
}

TEST_F(SessionTest, ListPagesWithinRobot) {
  ASSERT_TRUE(db_->CreateRobot(Robot("hand-2")).get().ok());
  for (const char* id : {"s3", "s1", "s2"}) {
    ASSERT_TRUE(db_->CreateSession(Session("hand-1", id)).get().ok());
  }
  ASSERT_TRUE(db_->CreateSession(Session("hand-2", "s0")).get().ok());
  EXPECT_THAT(Ids(*db_->ListSessions("hand-1", "", 2)), ElementsAre("s1", "s2"));
  EXPECT_THAT(Ids(*db_->ListSessions("hand-1", "s2", 2)), ElementsAre("s3"));
  EXPECT_THAT(Ids(*db_->ListSessions("hand-2", "", 10)), ElementsAre("s0"));
  EXPECT_EQ(db_->ListSessions("hand-9", "", 10).status(),
            absl::NotFoundError("robot \"hand-9\" not found"));
}

TEST_F(SessionTest, SealIsIdempotent) {
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s1")).get().ok());
  absl::StatusOr<SessionRow> sealed = db_->SealSession("hand-1", "s1").get();
  ASSERT_TRUE(sealed.ok()) << sealed.status();
  EXPECT_EQ(sealed->state, SessionState::kSealed);
  EXPECT_GT(sealed->seal_time_us, 0);
  EXPECT_EQ(db_->GetSession("hand-1", "s1")->state, SessionState::kSealed);
  absl::StatusOr<SessionRow> again = db_->SealSession("hand-1", "s1").get();
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->seal_time_us, sealed->seal_time_us);
  EXPECT_EQ(db_->SealSession("hand-1", "s9").get().status().code(), absl::StatusCode::kNotFound);
}

TEST_F(SessionTest, DeleteTakesBatches) {
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s1")).get().ok());
  ASSERT_TRUE(db_->AppendBatch(Batch(0)).get().ok());
  ASSERT_TRUE(db_->DeleteSession("hand-1", "s1").get().ok());
  EXPECT_EQ(db_->GetSession("hand-1", "s1").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(db_->DeleteSession("hand-1", "s1").get(),
            absl::NotFoundError("session \"robots/hand-1/sessions/s1\" not found"));
  RawDb raw(path_);
  EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM batches"), "0");
  EXPECT_EQ(raw.QueryText("SELECT COUNT(*) FROM session_counters"), "0");
}

// --- Tokens -----------------------------------------------------------------

class TokenTest : public DatabaseTestBase {
 protected:
  static TokenRow Token(const std::string& id, const std::string& hash, Role role) {
    TokenRow row;
    row.id = id;
    row.hash = hash;
    row.role = role;
    row.robot_id = role == Role::kRobot ? "hand-1" : "";
    row.label = "label of " + id;
    return row;
  }
};

TEST_F(TokenTest, CreateFindListRevoke) {
  ASSERT_TRUE(db_->CreateToken(Token("tok-b", "hash-b", Role::kRobot)).get().ok());
  ASSERT_TRUE(db_->CreateToken(Token("tok-a", "hash-a", Role::kAdmin)).get().ok());

  absl::StatusOr<std::optional<TokenRow>> found = db_->FindTokenByHash("hash-b");
  ASSERT_TRUE(found.ok()) << found.status();
  ASSERT_TRUE(found->has_value());
  EXPECT_EQ((*found)->id, "tok-b");
  EXPECT_EQ((*found)->role, Role::kRobot);
  EXPECT_EQ((*found)->robot_id, "hand-1");
  EXPECT_EQ((*found)->label, "label of tok-b");
  EXPECT_GT((*found)->create_time_us, 0);
  EXPECT_FALSE(db_->FindTokenByHash("hash-x")->has_value());

  absl::StatusOr<std::vector<TokenRow>> tokens = db_->ListTokens();
  ASSERT_TRUE(tokens.ok());
  ASSERT_EQ(tokens->size(), 2u);
  EXPECT_EQ((*tokens)[0].id, "tok-a");
  EXPECT_EQ((*tokens)[1].id, "tok-b");

  ASSERT_TRUE(db_->RevokeToken("tok-b").get().ok());
  EXPECT_FALSE(db_->FindTokenByHash("hash-b")->has_value());
  EXPECT_EQ(db_->RevokeToken("tok-b").get(), absl::NotFoundError("token \"tok-b\" not found"));
  EXPECT_EQ(db_->ListTokens()->size(), 1u);
}

TEST_F(TokenTest, DuplicatesAndBadRows) {
  ASSERT_TRUE(db_->CreateToken(Token("tok-a", "hash-a", Role::kReader)).get().ok());
  EXPECT_EQ(db_->CreateToken(Token("tok-a", "hash-z", Role::kReader)).get(),
            absl::AlreadyExistsError("token \"tok-a\" already exists"));
  EXPECT_EQ(db_->CreateToken(Token("tok-z", "hash-a", Role::kReader)).get().code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(db_->CreateToken(Token("tok-y", "", Role::kReader)).get().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db_->CreateToken(Token("tok-y", "hash-y", static_cast<Role>(7))).get().code(),
            absl::StatusCode::kInvalidArgument);
}

// --- Durability ---------------------------------------------------------------

class DurabilityTest : public DatabaseTestBase {};

TEST_F(DurabilityTest, ReopenReadsEverythingBack) {
  CreateHandAndSession();
  ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s2")).get().ok());
  const int64_t seal_time_us = db_->SealSession("hand-1", "s2").get()->seal_time_us;
  for (int seq = 0; seq < 10; ++seq) ASSERT_TRUE(db_->AppendBatch(Batch(seq)).get().ok());
  TokenRow token;
  token.id = "tok-1";
  token.hash = "h1";
  ASSERT_TRUE(db_->CreateToken(token).get().ok());
  const int64_t robot_time = db_->GetRobot("hand-1")->create_time_us;

  Reopen();
  EXPECT_EQ(db_->GetRobot("hand-1")->create_time_us, robot_time);
  EXPECT_EQ(db_->GetSession("hand-1", "s1")->state, SessionState::kOpen);
  EXPECT_EQ(db_->GetSession("hand-1", "s2")->state, SessionState::kSealed);
  EXPECT_EQ(db_->GetSession("hand-1", "s2")->seal_time_us, seal_time_us);
  EXPECT_TRUE(db_->FindTokenByHash("h1")->has_value());
  absl::StatusOr<UploadStatusRow> status = db_->GetUploadStatus("hand-1", "s1");
  ASSERT_TRUE(status.ok());
  EXPECT_EQ(status->next_seq, 10);
  EXPECT_EQ(status->mocap_frames, 100);
  int64_t expected_seq = 0;
  ASSERT_TRUE(db_->ReadBatches("hand-1", "s1", 0,
                               [&](BatchRow& row) {
                                 BatchRow want = Batch(expected_seq++);
                                 EXPECT_EQ(row.seq, want.seq);
                                 EXPECT_EQ(row.payload, want.payload);
                                 EXPECT_EQ(row.summary, want.summary);
                                 EXPECT_EQ(row.content_hash, want.content_hash);
                                 return true;
                               })
                  .ok());
  EXPECT_EQ(expected_seq, 10);
}

TEST_F(DurabilityTest, DestructorDrainsQueuedWrites) {
  CreateHandAndSession();
  std::vector<std::future<absl::StatusOr<AppendResult>>> results;
  for (int seq = 0; seq < 20; ++seq) results.push_back(db_->AppendBatch(Batch(seq)));
  db_.reset();  // without Flush: the destructor must commit all of them
  for (auto& result : results) EXPECT_TRUE(result.get().ok());
  Reopen();
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 20);
}

TEST_F(DurabilityTest, FlushWaitsForEverythingQueued) {
  CreateHandAndSession();
  std::vector<std::future<absl::StatusOr<AppendResult>>> results;
  for (int seq = 0; seq < 10; ++seq) results.push_back(db_->AppendBatch(Batch(seq)));
  db_->Flush();
  for (auto& result : results) {
    EXPECT_EQ(result.wait_for(std::chrono::seconds(0)), std::future_status::ready);
  }
  EXPECT_EQ(db_->GetUploadStatus("hand-1", "s1")->next_seq, 10);
}

// kill -9 in the middle of uploading: every acknowledged batch survives and
// the counters agree with the stored batches.
TEST(CrashTest, KillNineKeepsAcknowledgedBatches) {
  ScratchDir dir;
  const std::string path = dir.File("calib.db");
  int acks[2];
  ASSERT_EQ(pipe(acks), 0);
  pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // Child: upload forever, reporting each acknowledged seq.
    close(acks[0]);
    auto db = Database::Open({.path = path});
    if (!db.ok() || !(*db)->CreateRobot(Robot("hand-1")).get().ok() ||
        !(*db)->CreateSession(Session("hand-1", "s1")).get().ok()) {
      _exit(2);
    }
    for (int64_t seq = 0;; ++seq) {
      if (!(*db)->AppendBatch(Batch(seq)).get().ok()) _exit(3);
      if (write(acks[1], &seq, sizeof(seq)) != sizeof(seq)) _exit(4);
    }
  }
  close(acks[1]);
  int64_t last_ack = -1;
  while (last_ack < 30) {
    ASSERT_EQ(read(acks[0], &last_ack, sizeof(last_ack)), static_cast<ssize_t>(sizeof(last_ack)));
  }
  kill(child, SIGKILL);
  int wait_status = 0;
  ASSERT_EQ(waitpid(child, &wait_status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(wait_status));
  close(acks[0]);

  absl::StatusOr<std::unique_ptr<Database>> db = Database::Open({.path = path});
  ASSERT_TRUE(db.ok()) << db.status();
  absl::StatusOr<UploadStatusRow> status = (*db)->GetUploadStatus("hand-1", "s1");
  ASSERT_TRUE(status.ok()) << status.status();
  EXPECT_GE(status->next_seq, last_ack + 1);
  int64_t batches = 0, frames = 0;
  ASSERT_TRUE((*db)
                  ->ReadBatches("hand-1", "s1", 0,
                                [&](BatchRow& row) {
                                  EXPECT_EQ(row.seq, batches);
                                  EXPECT_EQ(row.payload, Batch(row.seq).payload);
                                  ++batches;
                                  frames += row.mocap_frames;
                                  return true;
                                })
                  .ok());
  EXPECT_EQ(batches, status->next_seq);
  EXPECT_EQ(frames, status->mocap_frames);
  // And uploading resumes at next_seq.
  EXPECT_TRUE((*db)->AppendBatch(Batch(status->next_seq)).get().ok());
}

// --- Concurrency ------------------------------------------------------------

// Readers running while the writer commits always see consistent snapshots:
// gap-free seqs, totals matching the batch count, and never going backwards.
TEST(ConcurrencyTest, ReadersWhileWriting) {
  ScratchDir dir;
  absl::StatusOr<std::unique_ptr<Database>> opened =
      Database::Open({.path = dir.File("calib.db"), .reader_connections = 2});
  ASSERT_TRUE(opened.ok());
  Database& db = **opened;
  ASSERT_TRUE(db.CreateRobot(Robot("hand-1")).get().ok());
  ASSERT_TRUE(db.CreateSession(Session("hand-1", "s1")).get().ok());

  constexpr int kBatches = 120;
  std::atomic<bool> done{false};
  std::atomic<int> failures{0};
  auto reader = [&] {
    int64_t last_seen = 0;
    // One more pass after `done` so every reader sees the final state.
    for (bool last_pass = false; !last_pass;) {
      last_pass = done.load();
      absl::StatusOr<UploadStatusRow> status = db.GetUploadStatus("hand-1", "s1");
      if (!status.ok() || status->next_seq < last_seen ||
          status->mocap_frames != 10 * status->next_seq) {
        ++failures;
      }
      if (status.ok()) last_seen = status->next_seq;
      int64_t count = 0;
      absl::Status read = db.ReadBatches("hand-1", "s1", 0, [&](BatchRow& row) {
        if (row.seq != count++ || row.payload != Batch(row.seq).payload) ++failures;
        return true;
      });
      if (!read.ok() || count < last_seen) ++failures;
      last_seen = std::max(last_seen, count);
    }
    if (last_seen != kBatches) ++failures;
  };
  std::vector<std::thread> readers;
  for (int i = 0; i < 4; ++i) readers.emplace_back(reader);
  // Queue in bursts of 10 so some transactions coalesce several batches.
  for (int seq = 0; seq < kBatches; seq += 10) {
    std::vector<std::future<absl::StatusOr<AppendResult>>> burst;
    for (int k = seq; k < seq + 10; ++k) burst.push_back(db.AppendBatch(Batch(k)));
    for (auto& result : burst) EXPECT_TRUE(result.get().ok());
  }
  done = true;
  for (std::thread& thread : readers) thread.join();
  EXPECT_EQ(failures.load(), 0);
}

}  // namespace
}  // namespace calib::storage
