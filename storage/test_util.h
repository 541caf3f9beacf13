// Helpers shared by the storage unit tests.
#ifndef CALIB_STORAGE_TEST_UTIL_H_
#define CALIB_STORAGE_TEST_UTIL_H_

#include <sqlite3.h>
#include <stdlib.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gtest/gtest.h"
#include "storage/database.h"

namespace calib::storage::testing {

// A fresh directory under the system temp dir, removed with its contents.
class ScratchDir {
 public:
  ScratchDir() {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "calib-storage-XXXXXX").string();
    char* made = mkdtemp(pattern.data());
    if (made == nullptr) ADD_FAILURE() << "mkdtemp failed for " << pattern;
    path_ = pattern;
  }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;

  // `name` inside the directory.
  std::string File(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// A raw SQLite connection for poking at a database behind the store's back.
class RawDb {
 public:
  explicit RawDb(const std::string& path) {
    EXPECT_EQ(sqlite3_open(path.c_str(), &db_), SQLITE_OK) << path;
  }
  ~RawDb() { sqlite3_close(db_); }
  RawDb(const RawDb&) = delete;
  RawDb& operator=(const RawDb&) = delete;

  // Runs `sql`; returns the SQLite result code.
  int Exec(const std::string& sql) {
    return sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  }
  // The first column of the first row of `sql` as text ("" when no row).
  std::string QueryText(const std::string& sql) {
    sqlite3_stmt* stmt = nullptr;
    std::string out;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK &&
        sqlite3_step(stmt) == SQLITE_ROW && sqlite3_column_text(stmt, 0) != nullptr) {
      out = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
    }
    sqlite3_finalize(stmt);
    return out;
  }
  sqlite3* raw() { return db_; }

 private:
  sqlite3* db_ = nullptr;
};

inline RobotRow Robot(const std::string& id, const std::string& request_id = "") {
  RobotRow row;
  row.id = id;
  row.request_id = request_id;
  row.body = "robot-body-" + id;
  return row;
}

inline SessionRow Session(const std::string& robot_id, const std::string& id,
                          const std::string& request_id = "") {
  SessionRow row;
  row.robot_id = robot_id;
  row.id = id;
  row.request_id = request_id;
  row.body = "session-body-" + id;
  return row;
}

// A stand-in for a SHA-256: 32 bytes, distinct per n ("000...01000").
inline std::string TestHash(int64_t n) { return absl::StrFormat("%032d", n); }

// Batch `seq` of hand-1/s1 covers [seq, seq + 1) seconds: 10 mocap frames
// over [seq, seq + 0.9] and 20 sensor samples over [seq, seq + 0.95].
inline BatchRow Batch(int64_t seq, const std::string& robot_id = "hand-1",
                      const std::string& session_id = "s1") {
  BatchRow row;
  row.robot_id = robot_id;
  row.session_id = session_id;
  row.seq = seq;
  row.payload = absl::StrCat("payload-", robot_id, "-", session_id, "-", seq);
  row.summary = absl::StrCat("summary-", seq);
  row.content_hash = TestHash(1000 + seq);
  row.mocap_frames = 10;
  row.sensor_samples = 20;
  row.mocap_first_s = static_cast<double>(seq);
  row.mocap_last_s = seq + 0.9;
  row.sensor_first_s = static_cast<double>(seq);
  row.sensor_last_s = seq + 0.95;
  return row;
}

// A fixture with a database in a fresh directory.
class DatabaseTestBase : public ::testing::Test {
 protected:
  void SetUp() override { Reopen(); }

  // Closes (draining the writer) and reopens the database.
  void Reopen(Options options = {}) {
    db_.reset();
    options.path = path_;
    absl::StatusOr<std::unique_ptr<Database>> db = Database::Open(options);
    ASSERT_TRUE(db.ok()) << db.status();
    db_ = *std::move(db);
  }

  // Creates robot hand-1 with session s1.
  void CreateHandAndSession() {
    ASSERT_TRUE(db_->CreateRobot(Robot("hand-1")).get().ok());
    ASSERT_TRUE(db_->CreateSession(Session("hand-1", "s1")).get().ok());
  }

  ScratchDir dir_;
  std::string path_ = dir_.File("calib.db");
  std::unique_ptr<Database> db_;
};

}  // namespace calib::storage::testing

#endif  // CALIB_STORAGE_TEST_UTIL_H_
