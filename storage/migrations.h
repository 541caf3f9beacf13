// The schema history of the calib database and the code that applies it.
//
// The schema version is PRAGMA user_version. Each migration moves it from
// version-1 to version in one transaction, so a crash mid-upgrade leaves the
// previous version intact. Released migrations are never edited: append new
// ones to the end of the list.
#ifndef CALIB_STORAGE_MIGRATIONS_H_
#define CALIB_STORAGE_MIGRATIONS_H_

#include <span>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "storage/sqlite.h"

namespace calib::storage::internal {

struct Migration {
  int version;             // user_version after this migration; 1, 2, 3, ...
  absl::string_view name;  // for error messages
  absl::string_view sql;   // one or more statements
};

// calib's migrations, in version order.
std::span<const Migration> SchemaMigrations();

// The version a fully migrated database has.
int LatestSchemaVersion();

// PRAGMA user_version of `conn`'s database.
absl::StatusOr<int> SchemaVersion(Connection& conn);

// FAILED_PRECONDITION naming the path when the database's version is newer
// than the last of `migrations` (it was written by a newer build).
absl::Status CheckNotNewer(Connection& conn, std::span<const Migration> migrations);

// Applies, each in its own IMMEDIATE transaction, the migrations newer than
// the database's version. `migrations` must be numbered 1..N in order.
// FAILED_PRECONDITION naming the path when the database is newer than N (it
// was written by a newer build); the SQLite error naming the migration when
// one fails (that migration is rolled back, earlier ones stay).
absl::Status ApplyMigrations(Connection& conn, std::span<const Migration> migrations);

}  // namespace calib::storage::internal

#endif  // CALIB_STORAGE_MIGRATIONS_H_
