// Thin RAII layer over the SQLite C API used by the storage internals: a
// connection with a per-connection prepared-statement cache, a statement lease
// that resets itself, and mapping of SQLite result codes to absl::Status.
//
// Not thread-safe: a Connection (and its statements) is used by one thread at
// a time (the writer thread, or whoever holds a reader-pool lease).
#ifndef CALIB_STORAGE_SQLITE_H_
#define CALIB_STORAGE_SQLITE_H_

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "storage/status_macros.h"

namespace calib::storage::internal {

// The status for SQLite result `rc` on `db` (which may be null), prefixed with
// `context`: BUSY/LOCKED/CANTOPEN/IOERR -> UNAVAILABLE, FULL ->
// RESOURCE_EXHAUSTED, anything else -> INTERNAL.
absl::Status SqliteStatus(sqlite3* db, int rc, absl::string_view context);

// True for SQLITE_BUSY / SQLITE_LOCKED and their extended codes.
bool IsBusy(int rc);

class Statement;

class Connection {
 public:
  enum class Mode { kReadWrite, kReadOnly };

  // Opens `path` (creating it in kReadWrite mode) with extended result codes,
  // the busy timeout and foreign_keys=ON. Errors name the path.
  static absl::StatusOr<std::unique_ptr<Connection>> Open(const std::string& path, Mode mode,
                                                          int busy_timeout_ms);
  ~Connection();

  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // Runs one or more statements that return no rows needed (PRAGMAs, DDL).
  absl::Status Exec(absl::string_view sql);

  // Runs one statement through the cache, ignoring any rows.
  absl::Status Run(absl::string_view sql);

  // The cached prepared statement for `sql`, prepared on first use. The
  // returned lease resets the statement when destroyed; one lease per SQL text
  // may be live at a time.
  absl::StatusOr<Statement> Prepare(absl::string_view sql);

  // The status for result `rc` of an operation on this connection; the
  // message names the database path, `context` and SQLite's explanation.
  absl::Status Error(int rc, absl::string_view context) const;

  sqlite3* raw() const { return db_; }
  const std::string& path() const { return path_; }
  bool in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }
  // Rows changed by the last INSERT/UPDATE/DELETE.
  int64_t changes() const { return sqlite3_changes64(db_); }

 private:
  struct Cached {
    sqlite3_stmt* stmt = nullptr;
    bool leased = false;
  };
  friend class Statement;

  Connection(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

  sqlite3* db_;
  std::string path_;
  std::unordered_map<std::string, Cached> cache_;
};

// A leased prepared statement. Binds do not copy text/blob data
// (SQLITE_STATIC): the bound bytes must stay alive until the lease is gone.
// A failed bind is remembered and reported by the next Step()/Run().
class Statement {
 public:
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&&) = delete;
  ~Statement();

  // Binders; `index` is 1-based as in SQLite.
  Statement& Bind(int index, int64_t value);
  Statement& Bind(int index, double value);
  Statement& BindText(int index, absl::string_view value);
  Statement& BindBlob(int index, absl::string_view value);
  Statement& BindNull(int index);

  // Steps once: true when a row is available, false when done.
  absl::StatusOr<bool> Step();
  // Steps to completion, ignoring rows (INSERT/UPDATE/DELETE).
  absl::Status Run();

  int64_t ColumnInt64(int column) const { return sqlite3_column_int64(stmt_, column); }
  double ColumnDouble(int column) const { return sqlite3_column_double(stmt_, column); }
  bool ColumnIsNull(int column) const { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }
  // Text or blob column as bytes ("" for NULL).
  std::string ColumnString(int column) const;

 private:
  friend class Connection;
  Statement(Connection* conn, Connection::Cached* cached) : conn_(conn), cached_(cached) {
    stmt_ = cached->stmt;
  }
  void NoteBind(int rc, int index);

  Connection* conn_;
  Connection::Cached* cached_;
  sqlite3_stmt* stmt_;
  int bind_rc_ = SQLITE_OK;
  int bind_index_ = 0;
};

}  // namespace calib::storage::internal

#endif  // CALIB_STORAGE_SQLITE_H_
