// Robots and sessions.
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "calib/check.h"
#include "storage/ops.h"

namespace calib::storage::internal {
namespace {

constexpr absl::string_view kRobotColumns =
    "id, request_id, body, create_time_us, model_sha256";
constexpr absl::string_view kSessionColumns =
    "robot_id, id, request_id, body, state, create_time_us, seal_time_us";

RobotRow ReadRobot(const Statement& stmt) {
  return RobotRow{.id = stmt.ColumnString(0),
                  .request_id = stmt.ColumnString(1),
                  .body = stmt.ColumnString(2),
                  .create_time_us = stmt.ColumnInt64(3),
                  .model_sha256 = stmt.ColumnIsNull(4) ? "" : stmt.ColumnString(4),
                  .model_snapshot = {}};
}

SessionRow ReadSession(const Statement& stmt) {
  return SessionRow{.robot_id = stmt.ColumnString(0),
                    .id = stmt.ColumnString(1),
                    .request_id = stmt.ColumnString(2),
                    .body = stmt.ColumnString(3),
                    .state = static_cast<SessionState>(stmt.ColumnInt64(4)),
                    .create_time_us = stmt.ColumnInt64(5),
                    .seal_time_us = stmt.ColumnInt64(6)};
}

// The robot, or nullopt when absent.
absl::StatusOr<std::optional<RobotRow>> FindRobot(Connection& conn, const std::string& id) {
  static const std::string sql =
      absl::StrCat("SELECT ", kRobotColumns, " FROM robots WHERE id = ?1");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return std::nullopt;
  return ReadRobot(stmt);
}

absl::StatusOr<std::optional<SessionRow>> FindSession(Connection& conn, const std::string& robot_id,
                                                      const std::string& id) {
  static const std::string sql =
      absl::StrCat("SELECT ", kSessionColumns, " FROM sessions WHERE robot_id = ?1 AND id = ?2");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id).BindText(2, id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return std::nullopt;
  return ReadSession(stmt);
}

}  // namespace

std::string RobotName(absl::string_view id) { return absl::StrCat("robot \"", id, "\""); }

std::string SessionName(absl::string_view robot_id, absl::string_view id) {
  return absl::StrCat("session \"robots/", robot_id, "/sessions/", id, "\"");
}

std::string TokenName(absl::string_view id) { return absl::StrCat("token \"", id, "\""); }

int64_t NowMicros() { return absl::ToUnixMicros(absl::Now()); }

// --- Robots -------------------------------------------------------------------

absl::StatusOr<RobotRow> InsertRobot(Connection& conn, const RobotRow& row) {
  // A taken id is an idempotent retry when the stored create carried the same
  // non-empty request_id: hand back what the first attempt stored.
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<RobotRow> stored, FindRobot(conn, row.id));
  if (stored.has_value()) {
    if (!row.request_id.empty() && stored->request_id == row.request_id) return *stored;
    return absl::AlreadyExistsError(absl::StrCat(RobotName(row.id), " already exists"));
  }
  RobotRow created = row;
  created.create_time_us = NowMicros();
  if (!created.model_sha256.empty()) {
    // Content-addressed: a stored snapshot with this hash is this snapshot.
    CALIB_STORAGE_ASSIGN_OR_RETURN(
        Statement snapshot,
        conn.Prepare("INSERT OR IGNORE INTO model_snapshots (sha256, create_time_us, body) "
                     "VALUES (?1, ?2, ?3)"));
    snapshot.BindText(1, created.model_sha256)
        .Bind(2, created.create_time_us)
        .BindBlob(3, created.model_snapshot);
    CALIB_STORAGE_RETURN_IF_ERROR(snapshot.Run());
  }
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt,
      conn.Prepare("INSERT INTO robots (id, request_id, body, create_time_us, model_sha256) "
                   "VALUES (?1, ?2, ?3, ?4, NULLIF(?5, ''))"));
  stmt.BindText(1, created.id)
      .BindText(2, created.request_id)
      .BindBlob(3, created.body)
      .Bind(4, created.create_time_us)
      .BindText(5, created.model_sha256);
  CALIB_STORAGE_RETURN_IF_ERROR(stmt.Run());
  created.model_snapshot.clear();
  return created;
}

absl::Status DeleteRobot(Connection& conn, const std::string& id, bool force) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<RobotRow> stored, FindRobot(conn, id));
  if (!stored.has_value()) return absl::NotFoundError(absl::StrCat(RobotName(id), " not found"));
  if (!force) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(
        Statement count, conn.Prepare("SELECT (SELECT COUNT(*) FROM sessions WHERE robot_id = ?1), "
                                      "(SELECT COUNT(*) FROM calibrations WHERE robot_id = ?1)"));
    count.BindText(1, id);
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, count.Step());
    CALIB_CHECK(has_row);
    const int64_t sessions = count.ColumnInt64(0);
    const int64_t calibrations = count.ColumnInt64(1);
    if (sessions > 0 || calibrations > 0) {
      std::string message = absl::StrCat(RobotName(id), " has ");
      if (sessions > 0) {
        absl::StrAppend(&message, sessions, sessions == 1 ? " session" : " sessions");
      }
      if (sessions > 0 && calibrations > 0) absl::StrAppend(&message, " and ");
      if (calibrations > 0) {
        absl::StrAppend(&message, calibrations,
                        calibrations == 1 ? " calibration" : " calibrations");
      }
      // Calibrations have no delete of their own: they go with their robot.
      absl::StrAppend(&message, calibrations > 0 ? "; delete with force"
                                                 : "; delete them first or delete with force");
      return absl::FailedPreconditionError(message);
    }
  }
  // ON DELETE CASCADE takes the sessions, their counters and batches, and the
  // calibrations and their results along.
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement del, conn.Prepare("DELETE FROM robots WHERE id = ?1"));
  del.BindText(1, id);
  CALIB_STORAGE_RETURN_IF_ERROR(del.Run());
  // Its snapshot goes with the last robot that uses it.
  if (!stored->model_sha256.empty()) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(
        Statement snapshot,
        conn.Prepare("DELETE FROM model_snapshots WHERE sha256 = ?1 AND NOT EXISTS "
                     "(SELECT 1 FROM robots WHERE model_sha256 = ?1)"));
    snapshot.BindText(1, stored->model_sha256);
    CALIB_STORAGE_RETURN_IF_ERROR(snapshot.Run());
  }
  // The robot's tokens die with it, in the same transaction: a robot created
  // later under the same id is another robot, and must not be reachable with
  // a token handed to the first one. (tokens has no foreign key: a token may
  // be made before its robot exists.)
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement tokens,
                                 conn.Prepare("DELETE FROM tokens WHERE robot_id = ?1"));
  tokens.BindText(1, id);
  return tokens.Run();
}

absl::StatusOr<RobotRow> GetRobot(Connection& conn, const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<RobotRow> stored, FindRobot(conn, id));
  if (!stored.has_value()) return absl::NotFoundError(absl::StrCat(RobotName(id), " not found"));
  return *std::move(stored);
}

absl::StatusOr<std::string> GetModelSnapshot(Connection& conn, const std::string& sha256) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt, conn.Prepare("SELECT body FROM model_snapshots WHERE sha256 = ?1"));
  stmt.BindText(1, sha256);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) {
    return absl::NotFoundError(absl::StrCat("model snapshot ", sha256, " not found"));
  }
  return stmt.ColumnString(0);
}

absl::StatusOr<std::vector<RobotRow>> ListRobots(Connection& conn, const std::string& after_id,
                                                 int limit) {
  static const std::string sql =
      absl::StrCat("SELECT ", kRobotColumns, " FROM robots WHERE id > ?1 ORDER BY id LIMIT ?2");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, after_id).Bind(2, int64_t{limit});
  std::vector<RobotRow> rows;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return rows;
    rows.push_back(ReadRobot(stmt));
  }
}

// --- Sessions -----------------------------------------------------------------

absl::StatusOr<SessionRow> InsertSession(Connection& conn, const SessionRow& row) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<RobotRow> robot, FindRobot(conn, row.robot_id));
  if (!robot.has_value()) {
    return absl::NotFoundError(absl::StrCat(RobotName(row.robot_id), " not found"));
  }
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<SessionRow> stored,
                                 FindSession(conn, row.robot_id, row.id));
  if (stored.has_value()) {
    if (!row.request_id.empty() && stored->request_id == row.request_id) return *stored;
    return absl::AlreadyExistsError(
        absl::StrCat(SessionName(row.robot_id, row.id), " already exists"));
  }
  SessionRow created = row;
  created.state = SessionState::kOpen;
  created.create_time_us = NowMicros();
  created.seal_time_us = 0;
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement insert,
      conn.Prepare("INSERT INTO sessions "
                   "(robot_id, id, request_id, body, state, create_time_us, seal_time_us) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)"));
  insert.BindText(1, created.robot_id)
      .BindText(2, created.id)
      .BindText(3, created.request_id)
      .BindBlob(4, created.body)
      .Bind(5, int64_t{static_cast<int>(created.state)})
      .Bind(6, created.create_time_us)
      .Bind(7, created.seal_time_us);
  CALIB_STORAGE_RETURN_IF_ERROR(insert.Run());
  // Every session has its counters row from birth; AppendBatch relies on it.
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement counters,
      conn.Prepare("INSERT INTO session_counters (robot_id, session_id, next_seq, mocap_frames, "
                   "sensor_samples, stored_bytes, last_mocap_s, last_sensor_s) "
                   "VALUES (?1, ?2, 0, 0, 0, 0, NULL, NULL)"));
  counters.BindText(1, created.robot_id).BindText(2, created.id);
  CALIB_STORAGE_RETURN_IF_ERROR(counters.Run());
  return created;
}

absl::StatusOr<SessionRow> SealSession(Connection& conn, const std::string& robot_id,
                                       const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<SessionRow> stored, FindSession(conn, robot_id, id));
  if (!stored.has_value()) {
    return absl::NotFoundError(absl::StrCat(SessionName(robot_id, id), " not found"));
  }
  if (stored->state == SessionState::kSealed) return *std::move(stored);
  stored->state = SessionState::kSealed;
  stored->seal_time_us = NowMicros();
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement update,
                                 conn.Prepare("UPDATE sessions SET state = ?3, seal_time_us = ?4 "
                                              "WHERE robot_id = ?1 AND id = ?2"));
  update.BindText(1, robot_id)
      .BindText(2, id)
      .Bind(3, int64_t{static_cast<int>(SessionState::kSealed)})
      .Bind(4, stored->seal_time_us);
  CALIB_STORAGE_RETURN_IF_ERROR(update.Run());
  return *std::move(stored);
}

absl::Status DeleteSession(Connection& conn, const std::string& robot_id, const std::string& id) {
  // ON DELETE CASCADE removes the counters row and the batches.
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement del, conn.Prepare("DELETE FROM sessions WHERE robot_id = ?1 AND id = ?2"));
  del.BindText(1, robot_id).BindText(2, id);
  CALIB_STORAGE_RETURN_IF_ERROR(del.Run());
  if (conn.changes() == 0) {
    return absl::NotFoundError(absl::StrCat(SessionName(robot_id, id), " not found"));
  }
  return absl::OkStatus();
}

absl::StatusOr<SessionRow> GetSession(Connection& conn, const std::string& robot_id,
                                      const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<SessionRow> stored, FindSession(conn, robot_id, id));
  if (!stored.has_value()) {
    return absl::NotFoundError(absl::StrCat(SessionName(robot_id, id), " not found"));
  }
  return *std::move(stored);
}

absl::StatusOr<std::vector<SessionRow>> ListSessions(Connection& conn, const std::string& robot_id,
                                                     const std::string& after_id, int limit) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<RobotRow> robot, FindRobot(conn, robot_id));
  if (!robot.has_value()) {
    return absl::NotFoundError(absl::StrCat(RobotName(robot_id), " not found"));
  }
  static const std::string sql =
      absl::StrCat("SELECT ", kSessionColumns,
                   " FROM sessions WHERE robot_id = ?1 AND id > ?2 ORDER BY id LIMIT ?3");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id).BindText(2, after_id).Bind(3, int64_t{limit});
  std::vector<SessionRow> rows;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return rows;
    rows.push_back(ReadSession(stmt));
  }
}

}  // namespace calib::storage::internal
