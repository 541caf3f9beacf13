// Database: option checks, Open(), and the public operations, each routed to
// the writer thread (mutations) or the reader pool (reads).
#include "storage/database.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "storage/migrations.h"
#include "storage/ops.h"
#include "storage/reader_pool.h"
#include "storage/sqlite.h"
#include "storage/writer.h"

namespace calib::storage {

using internal::Connection;

namespace {

// New databases use 16 KiB pages: measured ~1.3x faster appends and ~2x
// faster reads of 350 KB payloads than the 4 KiB default. Only takes effect
// before the file's first table exists.
constexpr int kPageSizeBytes = 16384;

// The database holds token hashes and every sample: owner-only.
constexpr mode_t kFileMode = 0600;

// Creates the database file 0600 if absent, and tightens it (and a -wal or
// -shm left behind) to 0600 if present. SQLite creates -wal and -shm with the
// main file's permissions, so this covers the files it makes later too.
absl::Status MakeFilesPrivate(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, kFileMode);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("database \"", path, "\": cannot open: ", std::strerror(errno)));
  }
  const int rc = ::fchmod(fd, kFileMode);
  const int chmod_errno = errno;
  ::close(fd);
  if (rc != 0) {
    return absl::UnavailableError(absl::StrCat("database \"", path,
                                               "\": cannot make it private (mode 0600): ",
                                               std::strerror(chmod_errno)));
  }
  for (const char* suffix : {"-wal", "-shm"}) {
    const std::string file = path + suffix;
    if (::chmod(file.c_str(), kFileMode) != 0 && errno != ENOENT) {
      return absl::UnavailableError(absl::StrCat("database file \"", file,
                                                 "\": cannot make it private (mode 0600): ",
                                                 std::strerror(errno)));
    }
  }
  return absl::OkStatus();
}

// A future that is already resolved, for calls rejected before queuing.
template <typename R>
std::future<R> Ready(R value) {
  std::promise<R> promise;
  promise.set_value(std::move(value));
  return promise.get_future();
}

absl::Status CheckId(absl::string_view field, const std::string& value) {
  if (value.empty()) return absl::InvalidArgumentError(absl::StrCat(field, " must be non-empty"));
  return absl::OkStatus();
}

absl::Status CheckLimit(int limit) {
  if (limit < 0)
    return absl::InvalidArgumentError(absl::StrCat("limit is ", limit, "; must be >= 0"));
  return absl::OkStatus();
}

// Page cache of the writer connection beyond its largest coalesced
// transaction (B-tree interior pages, the counters, the op that crosses the
// byte limit is at most a batch).
constexpr int64_t kWriterCacheSlackBytes = int64_t{16} << 20;

// The connection-level settings of the writer connection. journal_mode=WAL
// is persistent in the file; the rest are per connection.
absl::Status ConfigureWriter(Connection& conn, int64_t max_coalesced_bytes) {
  CALIB_STORAGE_RETURN_IF_ERROR(conn.Exec(absl::StrCat("PRAGMA page_size = ", kPageSizeBytes)));
  CALIB_STORAGE_ASSIGN_OR_RETURN(internal::Statement wal,
                                 conn.Prepare("PRAGMA journal_mode = WAL"));
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, wal.Step());
  std::string mode = has_row ? wal.ColumnString(0) : "";
  if (mode != "wal") {
    return absl::UnavailableError(absl::StrCat(
        "database \"", conn.path(), "\": cannot enable WAL mode (journal_mode is \"", mode, "\")"));
  }
  // FULL makes every commit durable on power loss too, not only on a crash.
  CALIB_STORAGE_RETURN_IF_ERROR(conn.Exec("PRAGMA synchronous = FULL"));
  // A coalesced transaction's pages must fit the cache: with SQLite's
  // default (2 MB) each new page of a 64 MB transaction first evicts one,
  // spilling dirty pages to the WAL mid-transaction (11% of calibd's CPU in
  // a 100-robot ingest). Negative: a size in KiB. Pages are allocated as
  // used, so a server that only sees small writes stays small.
  CALIB_STORAGE_RETURN_IF_ERROR(conn.Exec(absl::StrCat(
      "PRAGMA cache_size = -", (max_coalesced_bytes + kWriterCacheSlackBytes) >> 10)));
  // Truncate the WAL back to 64 MiB after checkpoints, so one burst of
  // uploads does not leave a huge file behind.
  return conn.Exec("PRAGMA journal_size_limit = 67108864");
}

}  // namespace

absl::Status Options::Validate() const {
  if (path.empty()) return absl::InvalidArgumentError("path is empty; must name a file");
  if (path == ":memory:" || path.starts_with("file::memory:")) {
    return absl::InvalidArgumentError(absl::StrCat(
        "path is \"", path, "\"; must be a file (reader connections cannot share a memory db)"));
  }
  if (reader_connections < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("reader_connections is ", reader_connections, "; must be >= 1"));
  }
  if (max_coalesced_writes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_coalesced_writes is ", max_coalesced_writes, "; must be >= 1"));
  }
  if (max_coalesced_bytes < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_coalesced_bytes is ", max_coalesced_bytes, "; must be >= 1"));
  }
  if (busy_timeout_ms < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("busy_timeout_ms is ", busy_timeout_ms, "; must be >= 0"));
  }
  return absl::OkStatus();
}

class Database::Impl {
 public:
  Impl(std::unique_ptr<internal::ReaderPool> readers, std::unique_ptr<internal::Writer> writer)
      : readers_(std::move(readers)), writer_(std::move(writer)) {}

  // Drain the writer first; close its connection last, so SQLite
  // checkpoints the WAL into the main file on the way out.
  ~Impl() {
    writer_->Shutdown();
    readers_.reset();
    writer_.reset();
  }

  internal::ReaderPool& readers() { return *readers_; }
  internal::Writer& writer() { return *writer_; }

  // Runs a single-statement read on a pooled connection.
  template <typename F>
  auto Read(F fn) {
    internal::ReaderPool::Lease conn = readers_->Acquire();
    return fn(*conn);
  }

 private:
  std::unique_ptr<internal::ReaderPool> readers_;
  std::unique_ptr<internal::Writer> writer_;
};

absl::StatusOr<std::unique_ptr<Database>> Database::Open(const Options& options) {
  CALIB_STORAGE_RETURN_IF_ERROR(options.Validate());
  CALIB_STORAGE_RETURN_IF_ERROR(MakeFilesPrivate(options.path));
  // The writer connection creates the file, switches it to WAL and migrates
  // it before any reader opens it.
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      std::unique_ptr<Connection> conn,
      Connection::Open(options.path, Connection::Mode::kReadWrite, options.busy_timeout_ms));
  // Refuse a file from a newer build before changing anything in it.
  CALIB_STORAGE_RETURN_IF_ERROR(internal::CheckNotNewer(*conn, internal::SchemaMigrations()));
  CALIB_STORAGE_RETURN_IF_ERROR(ConfigureWriter(*conn, options.max_coalesced_bytes));
  CALIB_STORAGE_RETURN_IF_ERROR(internal::ApplyMigrations(*conn, internal::SchemaMigrations()));
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      std::unique_ptr<internal::ReaderPool> readers,
      internal::ReaderPool::Open(options.path, options.reader_connections,
                                 options.busy_timeout_ms));
  auto writer = std::make_unique<internal::Writer>(
      std::move(conn), internal::Writer::Limits{.max_ops = options.max_coalesced_writes,
                                                .max_bytes = options.max_coalesced_bytes},
      options.writer_thread_start);
  return std::unique_ptr<Database>(
      new Database(std::make_unique<Impl>(std::move(readers), std::move(writer))));
}

Database::Database(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Database::~Database() = default;

void Database::Flush() { impl_->writer().Flush(); }

// --- Robots -----------------------------------------------------------------

std::future<absl::StatusOr<RobotRow>> Database::CreateRobot(RobotRow row) {
  if (absl::Status s = CheckId("robot id", row.id); !s.ok()) {
    return Ready<absl::StatusOr<RobotRow>>(s);
  }
  if (row.model_snapshot.empty() != row.model_sha256.empty()) {
    return Ready<absl::StatusOr<RobotRow>>(absl::InvalidArgumentError(
        "robot row: model_sha256 and model_snapshot are given together or not at all"));
  }
  const int64_t bytes = static_cast<int64_t>(row.body.size() + row.model_snapshot.size());
  return impl_->writer().Submit(
      bytes, [row = std::move(row)](Connection& conn) { return internal::InsertRobot(conn, row); });
}

absl::StatusOr<std::string> Database::GetModelSnapshot(const std::string& sha256) {
  return impl_->Read([&](Connection& conn) { return internal::GetModelSnapshot(conn, sha256); });
}

absl::StatusOr<RobotRow> Database::GetRobot(const std::string& id) {
  return impl_->Read([&](Connection& conn) { return internal::GetRobot(conn, id); });
}

absl::StatusOr<std::vector<RobotRow>> Database::ListRobots(const std::string& after_id, int limit) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckLimit(limit));
  return impl_->Read([&](Connection& conn) { return internal::ListRobots(conn, after_id, limit); });
}

std::future<absl::Status> Database::DeleteRobot(const std::string& id, bool force) {
  return impl_->writer().Submit(
      0, [id, force](Connection& conn) { return internal::DeleteRobot(conn, id, force); });
}

// --- Sessions ---------------------------------------------------------------

std::future<absl::StatusOr<SessionRow>> Database::CreateSession(SessionRow row) {
  absl::Status valid = CheckId("session robot_id", row.robot_id);
  if (valid.ok()) valid = CheckId("session id", row.id);
  if (!valid.ok()) return Ready<absl::StatusOr<SessionRow>>(valid);
  const int64_t bytes = static_cast<int64_t>(row.body.size());
  return impl_->writer().Submit(bytes, [row = std::move(row)](Connection& conn) {
    return internal::InsertSession(conn, row);
  });
}

absl::StatusOr<SessionRow> Database::GetSession(const std::string& robot_id,
                                                const std::string& id) {
  return impl_->Read([&](Connection& conn) { return internal::GetSession(conn, robot_id, id); });
}

absl::StatusOr<std::vector<SessionRow>> Database::ListSessions(const std::string& robot_id,
                                                               const std::string& after_id,
                                                               int limit) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckLimit(limit));
  // The robot check and the listing share one snapshot.
  absl::StatusOr<std::vector<SessionRow>> rows;
  CALIB_STORAGE_RETURN_IF_ERROR(impl_->readers().InSnapshot([&](Connection& conn) {
    rows = internal::ListSessions(conn, robot_id, after_id, limit);
    return rows.status();
  }));
  return rows;
}

std::future<absl::StatusOr<SessionRow>> Database::SealSession(const std::string& robot_id,
                                                              const std::string& id) {
  return impl_->writer().Submit(
      0, [robot_id, id](Connection& conn) { return internal::SealSession(conn, robot_id, id); });
}

std::future<absl::Status> Database::DeleteSession(const std::string& robot_id,
                                                  const std::string& id) {
  return impl_->writer().Submit(
      0, [robot_id, id](Connection& conn) { return internal::DeleteSession(conn, robot_id, id); });
}

// --- Samples ----------------------------------------------------------------

std::future<absl::StatusOr<AppendResult>> Database::AppendBatch(BatchRow batch) {
  if (absl::Status s = internal::ValidateBatch(batch); !s.ok()) {
    return Ready<absl::StatusOr<AppendResult>>(s);
  }
  const int64_t bytes = static_cast<int64_t>(batch.payload.size() + batch.summary.size());
  return impl_->writer().Submit(bytes, [batch = std::move(batch)](Connection& conn) {
    return internal::AppendBatch(conn, batch);
  });
}

void Database::AppendBatch(BatchRow batch, std::shared_ptr<AppendChain> chain, AppendDone done) {
  const int64_t seq = batch.seq;
  const int64_t position = chain != nullptr ? chain->TakePosition() : 0;
  if (absl::Status s = internal::ValidateBatch(batch); !s.ok()) {
    if (chain != nullptr) chain->Refuse(position, seq);
    done(s);
    return;
  }
  const int64_t bytes = static_cast<int64_t>(batch.payload.size() + batch.summary.size());
  // The chain is marked inside the transaction too, so that a later batch
  // coalesced into the same transaction already sees the refusal.
  impl_->writer().SubmitThen(
      bytes,
      [batch = std::move(batch), chain,
       position](Connection& conn) -> absl::StatusOr<AppendResult> {
        if (chain != nullptr && chain->RefusedBefore(position)) {
          return absl::FailedPreconditionError(
              absl::StrFormat("batch seq=%d not stored: batch seq=%d of the same stream was "
                              "refused before it",
                              batch.seq, chain->refused_seq()));
        }
        absl::StatusOr<AppendResult> result = internal::AppendBatch(conn, batch);
        if (!result.ok() && chain != nullptr) chain->Refuse(position, batch.seq);
        return result;
      },
      std::function<void(absl::StatusOr<AppendResult>)>(
          [chain, position, seq, done = std::move(done)](absl::StatusOr<AppendResult> result) {
            if (!result.ok() && chain != nullptr) chain->Refuse(position, seq);
            done(std::move(result));
          }));
}

absl::StatusOr<UploadStatusRow> Database::GetUploadStatus(const std::string& robot_id,
                                                          const std::string& session_id) {
  return impl_->Read(
      [&](Connection& conn) { return internal::GetUploadStatus(conn, robot_id, session_id); });
}

absl::Status Database::ReadBatches(const std::string& robot_id, const std::string& session_id,
                                   int64_t start_seq, const std::function<bool(BatchRow&)>& visit) {
  return impl_->readers().InSnapshot([&](Connection& conn) {
    return internal::ReadBatches(conn, robot_id, session_id, start_seq, visit);
  });
}

absl::StatusOr<std::vector<std::string>> Database::BatchSummaries(const std::string& robot_id,
                                                                  const std::string& session_id) {
  absl::StatusOr<std::vector<std::string>> summaries;
  CALIB_STORAGE_RETURN_IF_ERROR(impl_->readers().InSnapshot([&](Connection& conn) {
    summaries = internal::BatchSummaries(conn, robot_id, session_id);
    return summaries.status();
  }));
  return summaries;
}

// --- Tokens -----------------------------------------------------------------

std::future<absl::Status> Database::CreateToken(TokenRow row) {
  absl::Status valid = CheckId("token id", row.id);
  if (valid.ok()) valid = CheckId("token hash", row.hash);
  const int role = static_cast<int>(row.role);
  if (valid.ok() &&
      (role < static_cast<int>(Role::kAdmin) || role > static_cast<int>(Role::kReader))) {
    valid = absl::InvalidArgumentError(absl::StrCat("token role is ", role, "; must be 1..3"));
  }
  if (!valid.ok()) return Ready<absl::Status>(valid);
  return impl_->writer().Submit(
      0, [row = std::move(row)](Connection& conn) { return internal::InsertToken(conn, row); });
}

absl::StatusOr<std::optional<TokenRow>> Database::FindTokenByHash(const std::string& hash) {
  return impl_->Read([&](Connection& conn) { return internal::FindTokenByHash(conn, hash); });
}

absl::StatusOr<std::vector<TokenRow>> Database::ListTokens() {
  return impl_->Read([](Connection& conn) { return internal::ListTokens(conn); });
}

std::future<absl::Status> Database::RevokeToken(const std::string& id) {
  return impl_->writer().Submit(0,
                                [id](Connection& conn) { return internal::DeleteToken(conn, id); });
}

// --- Calibrations -----------------------------------------------------------

std::future<absl::StatusOr<CalibrationRow>> Database::CreateCalibration(CalibrationRow row) {
  absl::Status valid = CheckId("calibration robot_id", row.robot_id);
  if (valid.ok()) valid = CheckId("calibration id", row.id);
  if (!valid.ok()) return Ready<absl::StatusOr<CalibrationRow>>(valid);
  const int64_t bytes = static_cast<int64_t>(row.body.size());
  return impl_->writer().Submit(bytes, [row = std::move(row)](Connection& conn) {
    return internal::InsertCalibration(conn, row);
  });
}

absl::StatusOr<CalibrationRow> Database::GetCalibration(const std::string& robot_id,
                                                        const std::string& id) {
  return impl_->Read(
      [&](Connection& conn) { return internal::GetCalibration(conn, robot_id, id); });
}

absl::StatusOr<std::vector<CalibrationRow>> Database::ListCalibrations(
    const std::string& robot_id, const std::string& after_id, int limit,
    std::optional<CalibrationState> state) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckLimit(limit));
  if (state.has_value()) {
    CALIB_STORAGE_RETURN_IF_ERROR(internal::ValidateCalibrationState("state filter", *state));
  }
  // The robot check and the listing share one snapshot.
  absl::StatusOr<std::vector<CalibrationRow>> rows;
  CALIB_STORAGE_RETURN_IF_ERROR(impl_->readers().InSnapshot([&](Connection& conn) {
    rows = internal::ListCalibrations(conn, robot_id, after_id, limit, state);
    return rows.status();
  }));
  return rows;
}

absl::StatusOr<std::vector<CalibrationRow>> Database::ListCalibrationsInState(
    CalibrationState state) {
  CALIB_STORAGE_RETURN_IF_ERROR(internal::ValidateCalibrationState("state", state));
  return impl_->Read(
      [&](Connection& conn) { return internal::ListCalibrationsInState(conn, state); });
}

std::future<absl::StatusOr<CalibrationRow>> Database::StartCalibration(const std::string& robot_id,
                                                                       const std::string& id) {
  return impl_->writer().Submit(0, [robot_id, id](Connection& conn) {
    return internal::StartCalibration(conn, robot_id, id);
  });
}

std::future<absl::StatusOr<bool>> Database::UpdateCalibrationProgress(const std::string& robot_id,
                                                                      const std::string& id,
                                                                      pipeline::Stage stage,
                                                                      double progress) {
  if (absl::Status s = internal::ValidateProgress(robot_id, id, progress); !s.ok()) {
    return Ready<absl::StatusOr<bool>>(s);
  }
  return impl_->writer().Submit(0, [robot_id, id, stage, progress](Connection& conn) {
    return internal::UpdateCalibrationProgress(conn, robot_id, id, stage, progress);
  });
}

std::future<absl::Status> Database::FinishCalibration(const std::string& robot_id,
                                                      const std::string& id,
                                                      CalibrationState final_state, int error_code,
                                                      const std::string& error_message,
                                                      const std::string& result,
                                                      const std::string& summary) {
  if (absl::Status s = internal::ValidateFinish(robot_id, id, final_state, error_code); !s.ok()) {
    return Ready<absl::Status>(s);
  }
  const bool succeeded = final_state == CalibrationState::kSucceeded;
  const bool failed = final_state == CalibrationState::kFailed;
  // Copy only what will be stored: a result can be megabytes.
  internal::FinishFields fields{.state = final_state,
                                .error_code = failed ? error_code : 0,
                                .error_message = failed ? error_message : std::string(),
                                .result = succeeded ? result : std::string(),
                                .summary = succeeded ? summary : std::string()};
  const int64_t bytes = static_cast<int64_t>(fields.result.size() + fields.summary.size());
  return impl_->writer().Submit(bytes,
                                [robot_id, id, fields = std::move(fields)](Connection& conn) {
                                  return internal::FinishCalibration(conn, robot_id, id, fields);
                                });
}

std::future<absl::StatusOr<ActiveCalibrationChangeRow>> Database::SetActiveCalibration(
    const std::string& robot_id, const std::string& calibration_id, const std::string& principal,
    const std::string& reason) {
  return impl_->writer().Submit(0, [=](Connection& conn) {
    return internal::SetActiveCalibration(conn, robot_id, calibration_id, principal, reason);
  });
}

absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> Database::GetActiveCalibration(
    const std::string& robot_id) {
  return impl_->Read(
      [&](Connection& conn) { return internal::GetActiveCalibration(conn, robot_id); });
}

absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> Database::ListActiveCalibrationChanges(
    const std::string& robot_id) {
  return impl_->Read(
      [&](Connection& conn) { return internal::ListActiveCalibrationChanges(conn, robot_id); });
}

std::future<absl::StatusOr<CalibrationRow>> Database::CancelCalibration(const std::string& robot_id,
                                                                        const std::string& id) {
  return impl_->writer().Submit(0, [robot_id, id](Connection& conn) {
    return internal::CancelCalibration(conn, robot_id, id);
  });
}

std::future<absl::StatusOr<CalibrationRow>> Database::ReleaseCalibration(const std::string& robot_id,
                                                                         const std::string& id) {
  return impl_->writer().Submit(0, [robot_id, id](Connection& conn) {
    return internal::ReleaseCalibration(conn, robot_id, id);
  });
}

std::future<absl::StatusOr<RecoveredCalibrations>> Database::RequeueInterruptedCalibrations(
    int max_attempts) {
  return impl_->writer().Submit(0, [max_attempts](Connection& conn) {
    return internal::RequeueInterruptedCalibrations(conn, max_attempts);
  });
}

absl::StatusOr<std::string> Database::GetCalibrationResult(const std::string& robot_id,
                                                           const std::string& id) {
  return impl_->Read(
      [&](Connection& conn) { return internal::GetCalibrationResult(conn, robot_id, id); });
}

}  // namespace calib::storage
