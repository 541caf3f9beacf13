#include "storage/sqlite.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "calib/check.h"

namespace calib::storage::internal {

absl::Status SqliteStatus(sqlite3* db, int rc, absl::string_view context) {
  // sqlite3_errmsg describes the most recent failure on db, which is rc's
  // when called right after it; fall back to the generic text otherwise.
  const char* detail = db != nullptr && (sqlite3_extended_errcode(db) & 0xff) == (rc & 0xff)
                           ? sqlite3_errmsg(db)
                           : sqlite3_errstr(rc);
  std::string message = absl::StrCat(context, ": ", detail, " (sqlite code ", rc, ")");
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR:
      return absl::UnavailableError(message);
    case SQLITE_FULL:
      return absl::ResourceExhaustedError(message);
    default:
      return absl::InternalError(message);
  }
}

bool IsBusy(int rc) { return (rc & 0xff) == SQLITE_BUSY || (rc & 0xff) == SQLITE_LOCKED; }

absl::StatusOr<std::unique_ptr<Connection>> Connection::Open(const std::string& path, Mode mode,
                                                             int busy_timeout_ms) {
  // Each connection is confined to one thread at a time, so SQLite's own
  // per-connection mutex is unnecessary (NOMUTEX).
  int flags =
      SQLITE_OPEN_NOMUTEX | (mode == Mode::kReadWrite ? SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE
                                                      : SQLITE_OPEN_READONLY);
  sqlite3* db = nullptr;
  int rc = sqlite3_open_v2(path.c_str(), &db, flags, nullptr);
  if (rc != SQLITE_OK) {
    absl::Status status = SqliteStatus(db, rc, absl::StrCat("opening database \"", path, "\""));
    sqlite3_close_v2(db);  // a handle is returned even on failure
    return status;
  }
  std::unique_ptr<Connection> conn(new Connection(db, path));
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, busy_timeout_ms);
  if (absl::Status s = conn->Exec("PRAGMA foreign_keys = ON"); !s.ok()) return s;
  return conn;
}

Connection::~Connection() {
  for (auto& [sql, cached] : cache_) {
    CALIB_CHECK(!cached.leased);
    sqlite3_finalize(cached.stmt);
  }
  sqlite3_close_v2(db_);
}

absl::Status Connection::Exec(absl::string_view sql) {
  std::string text(sql);
  char* err = nullptr;
  int rc = sqlite3_exec(db_, text.c_str(), nullptr, nullptr, &err);
  sqlite3_free(err);  // the same text is available from sqlite3_errmsg
  if (rc != SQLITE_OK) return Error(rc, absl::StrCat("executing \"", sql, "\""));
  return absl::OkStatus();
}

absl::Status Connection::Run(absl::string_view sql) {
  absl::StatusOr<Statement> stmt = Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  return stmt->Run();
}

absl::StatusOr<Statement> Connection::Prepare(absl::string_view sql) {
  auto [it, inserted] = cache_.try_emplace(std::string(sql));
  Cached& cached = it->second;
  if (inserted) {
    // SQLITE_PREPARE_PERSISTENT: these statements live as long as the
    // connection, so let SQLite allocate them outside its lookaside.
    int rc = sqlite3_prepare_v3(db_, it->first.data(), static_cast<int>(it->first.size()),
                                SQLITE_PREPARE_PERSISTENT, &cached.stmt, nullptr);
    if (rc != SQLITE_OK) {
      absl::Status status = Error(rc, absl::StrCat("preparing \"", sql, "\""));
      cache_.erase(it);
      return status;
    }
  }
  CALIB_CHECK(!cached.leased);
  cached.leased = true;
  return Statement(this, &cached);
}

absl::Status Connection::Error(int rc, absl::string_view context) const {
  return SqliteStatus(db_, rc, absl::StrCat("database \"", path_, "\": ", context));
}

Statement::Statement(Statement&& other) noexcept
    : conn_(other.conn_),
      cached_(std::exchange(other.cached_, nullptr)),
      stmt_(other.stmt_),
      bind_rc_(other.bind_rc_),
      bind_index_(other.bind_index_) {}

Statement::~Statement() {
  if (cached_ == nullptr) return;  // moved from
  // Reset's return value repeats the last step's error, already reported.
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
  cached_->leased = false;
}

void Statement::NoteBind(int rc, int index) {
  if (rc != SQLITE_OK && bind_rc_ == SQLITE_OK) {
    bind_rc_ = rc;
    bind_index_ = index;
  }
}

Statement& Statement::Bind(int index, int64_t value) {
  NoteBind(sqlite3_bind_int64(stmt_, index, value), index);
  return *this;
}

Statement& Statement::Bind(int index, double value) {
  NoteBind(sqlite3_bind_double(stmt_, index, value), index);
  return *this;
}

Statement& Statement::BindText(int index, absl::string_view value) {
  NoteBind(
      sqlite3_bind_text64(stmt_, index, value.data(), value.size(), SQLITE_STATIC, SQLITE_UTF8),
      index);
  return *this;
}

Statement& Statement::BindBlob(int index, absl::string_view value) {
  // A zero-length blob with a null data pointer would bind NULL; never pass
  // null so an empty string stays an empty blob.
  static const char kEmpty = 0;
  const char* data = value.empty() ? &kEmpty : value.data();
  NoteBind(sqlite3_bind_blob64(stmt_, index, data, value.size(), SQLITE_STATIC), index);
  return *this;
}

Statement& Statement::BindNull(int index) {
  NoteBind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

absl::StatusOr<bool> Statement::Step() {
  if (bind_rc_ != SQLITE_OK) {
    return conn_->Error(bind_rc_, absl::StrCat("binding parameter ", bind_index_, " of \"",
                                               sqlite3_sql(stmt_), "\""));
  }
  int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  return conn_->Error(rc, absl::StrCat("running \"", sqlite3_sql(stmt_), "\""));
}

absl::Status Statement::Run() {
  while (true) {
    absl::StatusOr<bool> row = Step();
    if (!row.ok()) return row.status();
    if (!*row) return absl::OkStatus();
  }
}

std::string Statement::ColumnString(int column) const {
  // Ask for the bytes after the pointer: sqlite3_column_bytes may convert.
  const void* data = sqlite3_column_blob(stmt_, column);
  int size = sqlite3_column_bytes(stmt_, column);
  if (data == nullptr || size <= 0) return std::string();
  return std::string(static_cast<const char*>(data), static_cast<size_t>(size));
}

}  // namespace calib::storage::internal
