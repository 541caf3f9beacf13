#include "storage/migrations.h"

#include "absl/strings/str_cat.h"
#include "calib/check.h"

namespace calib::storage::internal {
namespace {

// Version 1: robots, sessions, batches and tokens.
//  * batches is a rowid table with a unique (robot, session, seq) index rather
//    than WITHOUT ROWID: rows carry 300-400 KB payloads, which a WITHOUT ROWID
//    b-tree handles poorly (measured: ~1.5x slower appends, ~4x slower reads,
//    ~35x slower summary scans). The payload is the last column so reading
//    the small columns never walks its overflow pages.
//  * session_counters holds each session's running totals, updated in the
//    same transaction as each batch insert, so an append costs a few index
//    lookups whatever the session's length.
constexpr absl::string_view kV1Schema = R"sql(
CREATE TABLE robots(
  id TEXT PRIMARY KEY NOT NULL,
  request_id TEXT NOT NULL,
  body BLOB NOT NULL,
  create_time_us INTEGER NOT NULL
);

CREATE TABLE sessions(
  robot_id TEXT NOT NULL REFERENCES robots(id) ON DELETE CASCADE,
  id TEXT NOT NULL,
  request_id TEXT NOT NULL,
  body BLOB NOT NULL,
  state INTEGER NOT NULL CHECK (state IN (1, 2)),
  create_time_us INTEGER NOT NULL,
  seal_time_us INTEGER NOT NULL,
  PRIMARY KEY (robot_id, id)
);

CREATE TABLE session_counters(
  robot_id TEXT NOT NULL,
  session_id TEXT NOT NULL,
  next_seq INTEGER NOT NULL,
  mocap_frames INTEGER NOT NULL,
  sensor_samples INTEGER NOT NULL,
  stored_bytes INTEGER NOT NULL,
  last_mocap_s REAL,   -- NULL until the session has a mocap frame
  last_sensor_s REAL,  -- NULL until the session has a sensor sample
  PRIMARY KEY (robot_id, session_id),
  FOREIGN KEY (robot_id, session_id) REFERENCES sessions(robot_id, id) ON DELETE CASCADE
) WITHOUT ROWID;

CREATE TABLE batches(
  robot_id TEXT NOT NULL,
  session_id TEXT NOT NULL,
  seq INTEGER NOT NULL,
  content_hash INTEGER NOT NULL,
  mocap_frames INTEGER NOT NULL,
  sensor_samples INTEGER NOT NULL,
  mocap_first_s REAL NOT NULL,
  mocap_last_s REAL NOT NULL,
  sensor_first_s REAL NOT NULL,
  sensor_last_s REAL NOT NULL,
  summary BLOB NOT NULL,
  payload BLOB NOT NULL,
  FOREIGN KEY (robot_id, session_id) REFERENCES sessions(robot_id, id) ON DELETE CASCADE
);
CREATE UNIQUE INDEX batches_by_seq ON batches(robot_id, session_id, seq);

CREATE TABLE tokens(
  id TEXT PRIMARY KEY NOT NULL,
  hash TEXT NOT NULL UNIQUE,
  role INTEGER NOT NULL CHECK (role IN (1, 2, 3)),
  robot_id TEXT NOT NULL,
  label TEXT NOT NULL,
  create_time_us INTEGER NOT NULL
);
)sql";

// Version 2: calibration jobs and their results.
//  * A job row is small and rewritten on every progress update; its result
//    (megabytes with per-frame angles) lives in calibration_results, so those
//    rewrites and the Get/List reads never touch it. The result is the last
//    column for the same reason as a batch payload.
//  * calibrations_by_state serves the scheduler's "all QUEUED, oldest first"
//    view and start-up recovery's "all RUNNING". Each index entry ends with
//    the rowid, which breaks create_time ties in insertion order for free.
//  * No foreign key to sessions: a job names its sessions in its body and
//    outlives their deletion (its result stays meaningful).
constexpr absl::string_view kV2Calibrations = R"sql(
CREATE TABLE calibrations(
  robot_id TEXT NOT NULL REFERENCES robots(id) ON DELETE CASCADE,
  id TEXT NOT NULL,
  request_id TEXT NOT NULL,
  body BLOB NOT NULL,
  state INTEGER NOT NULL CHECK (state IN (1, 2, 3, 4, 5)),
  stage TEXT NOT NULL,
  progress REAL NOT NULL CHECK (progress >= 0 AND progress <= 1),
  create_time_us INTEGER NOT NULL,
  start_time_us INTEGER NOT NULL,
  finish_time_us INTEGER NOT NULL,
  error_code INTEGER NOT NULL,
  error_message TEXT NOT NULL,
  attempts INTEGER NOT NULL,
  cancel_requested INTEGER NOT NULL CHECK (cancel_requested IN (0, 1)),
  summary BLOB NOT NULL,
  PRIMARY KEY (robot_id, id)
);
CREATE INDEX calibrations_by_state ON calibrations(state, create_time_us);

CREATE TABLE calibration_results(
  robot_id TEXT NOT NULL,
  calibration_id TEXT NOT NULL,
  result BLOB NOT NULL,
  PRIMARY KEY (robot_id, calibration_id),
  FOREIGN KEY (robot_id, calibration_id) REFERENCES calibrations(robot_id, id) ON DELETE CASCADE
);
)sql";

// Version 3: SHA-256 content hashes. Duplicate detection trusted a 64-bit
// non-cryptographic hash, under which a clashing batch could be acked as a
// duplicate and never stored. New rows carry the payload's SHA-256 in
// content_sha256 (and content_hash 0); rows from before keep content_sha256
// NULL and their 64-bit content_hash, and a batch re-sent against one is
// compared by that old hash. Adding a column rewrites no row.
constexpr absl::string_view kV3ContentSha256 = R"sql(
ALTER TABLE batches ADD COLUMN content_sha256 BLOB;
)sql";

// Version 4: model snapshots. A robot compiles the exact files it was
// created with, held here once per content (sha256: the hex SHA-256 of the
// bundle's canonical encoding, calib/model_bundle.h), however many robots
// share them; the body is opaque here (a serialized
// calib.internal.ModelSnapshot). robots.model_sha256 names a robot's
// snapshot; robots from before keep it NULL and compile as they did (the
// built-in model by name, the stored MJCF document).
constexpr absl::string_view kV4ModelSnapshots = R"sql(
CREATE TABLE model_snapshots(
  sha256 TEXT PRIMARY KEY NOT NULL,
  create_time_us INTEGER NOT NULL,
  body BLOB NOT NULL
);
ALTER TABLE robots ADD COLUMN model_sha256 TEXT REFERENCES model_snapshots(sha256);
)sql";

// Version 5: the active calibration of each robot, as its history. Each
// change is a row (who, when, from which calibration to which, why); the
// active one is the `to_id` of the robot's highest change_id ('' = none: the
// manual tables). Append-only, so the record of what a robot's driver was
// given survives; it goes with the robot.
constexpr absl::string_view kV5ActiveCalibrations = R"sql(
CREATE TABLE active_calibration_changes(
  robot_id TEXT NOT NULL REFERENCES robots(id) ON DELETE CASCADE,
  change_id INTEGER NOT NULL CHECK (change_id >= 1),
  time_us INTEGER NOT NULL,
  principal TEXT NOT NULL,
  from_id TEXT NOT NULL,
  to_id TEXT NOT NULL,
  reason TEXT NOT NULL,
  PRIMARY KEY (robot_id, change_id)
);
)sql";

constexpr Migration kMigrations[] = {
    {1, "create robots, sessions, batches and tokens", kV1Schema},
    {2, "create calibrations and calibration_results", kV2Calibrations},
    {3, "add batches.content_sha256", kV3ContentSha256},
    {4, "create model_snapshots, add robots.model_sha256", kV4ModelSnapshots},
    {5, "create active_calibration_changes", kV5ActiveCalibrations},
};

// Runs one migration and bumps user_version, all in one transaction.
absl::Status ApplyOne(Connection& conn, const Migration& migration) {
  std::string what = absl::StrCat("migration ", migration.version, " (", migration.name, ")");
  if (absl::Status s = conn.Exec("BEGIN IMMEDIATE"); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat(what, ": ", s.message()));
  }
  // Re-read the version under the write lock: another process may have
  // migrated between our check and BEGIN.
  absl::StatusOr<int> version = SchemaVersion(conn);
  absl::Status status = version.status();
  if (status.ok() && *version < migration.version) {
    status = conn.Exec(migration.sql);
    if (status.ok()) {
      status = conn.Exec(absl::StrCat("PRAGMA user_version = ", migration.version));
    }
  }
  if (status.ok()) status = conn.Exec("COMMIT");
  if (!status.ok()) {
    if (conn.in_transaction()) (void)conn.Exec("ROLLBACK");
    return absl::Status(status.code(), absl::StrCat(what, " failed: ", status.message()));
  }
  return absl::OkStatus();
}

}  // namespace

std::span<const Migration> SchemaMigrations() { return kMigrations; }

int LatestSchemaVersion() { return SchemaMigrations().back().version; }

absl::StatusOr<int> SchemaVersion(Connection& conn) {
  absl::StatusOr<Statement> stmt = conn.Prepare("PRAGMA user_version");
  if (!stmt.ok()) return stmt.status();
  absl::StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  CALIB_CHECK(*row);
  return static_cast<int>(stmt->ColumnInt64(0));
}

absl::Status CheckNotNewer(Connection& conn, std::span<const Migration> migrations) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(int version, SchemaVersion(conn));
  const int latest = static_cast<int>(migrations.size());
  if (version > latest) {
    return absl::FailedPreconditionError(
        absl::StrCat("database \"", conn.path(), "\" has schema version ", version,
                     ", newer than the latest this build knows (", latest,
                     "); it was written by a newer calib: upgrade calibd or use another file"));
  }
  return absl::OkStatus();
}

absl::Status ApplyMigrations(Connection& conn, std::span<const Migration> migrations) {
  for (size_t i = 0; i < migrations.size(); ++i) {
    CALIB_CHECK(migrations[i].version == static_cast<int>(i) + 1);
  }
  CALIB_STORAGE_RETURN_IF_ERROR(CheckNotNewer(conn, migrations));
  CALIB_STORAGE_ASSIGN_OR_RETURN(int version, SchemaVersion(conn));
  for (const Migration& migration : migrations) {
    if (migration.version <= version) continue;
    CALIB_STORAGE_RETURN_IF_ERROR(ApplyOne(conn, migration));
  }
  return absl::OkStatus();
}

}  // namespace calib::storage::internal
