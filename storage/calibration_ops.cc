// Calibration jobs and their results. Each transition is a read-modify-write
// of one row on the writer thread, so the state check and the change are
// atomic without any conditional UPDATE.
#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "storage/ops.h"

namespace calib::storage::internal {
namespace {

constexpr absl::string_view kCalibrationColumns =
    "robot_id, id, request_id, body, state, stage, progress, create_time_us, start_time_us, "
    "finish_time_us, error_code, error_message, attempts, cancel_requested, summary";

// The range of gRPC status codes a FAILED job may carry (OK excluded).
constexpr int kFirstGrpcErrorCode = 1;
constexpr int kLastGrpcErrorCode = 16;

// The stage column holds the stage's name (pipeline::StageName): readable
// in the file, and what rows written before the enum hold.
absl::StatusOr<CalibrationRow> ReadCalibration(const Statement& stmt) {
  const std::string stage_name = stmt.ColumnString(5);
  const std::optional<pipeline::Stage> stage = pipeline::ParseStage(stage_name);
  if (!stage.has_value()) {
    return absl::InternalError(
        absl::StrFormat("%s: stored stage \"%s\" is not a stage",
                        CalibrationName(stmt.ColumnString(0), stmt.ColumnString(1)), stage_name));
  }
  return CalibrationRow{.robot_id = stmt.ColumnString(0),
                        .id = stmt.ColumnString(1),
                        .request_id = stmt.ColumnString(2),
                        .body = stmt.ColumnString(3),
                        .state = static_cast<CalibrationState>(stmt.ColumnInt64(4)),
                        .stage = *stage,
                        .progress = stmt.ColumnDouble(6),
                        .create_time_us = stmt.ColumnInt64(7),
                        .start_time_us = stmt.ColumnInt64(8),
                        .finish_time_us = stmt.ColumnInt64(9),
                        .error_code = static_cast<int>(stmt.ColumnInt64(10)),
                        .error_message = stmt.ColumnString(11),
                        .attempts = static_cast<int>(stmt.ColumnInt64(12)),
                        .cancel_requested = stmt.ColumnInt64(13) != 0,
                        .summary = stmt.ColumnString(14)};
}

int64_t StateValue(CalibrationState state) { return static_cast<int>(state); }

absl::string_view StateName(CalibrationState state) {
  switch (state) {
    case CalibrationState::kQueued:
      return "QUEUED";
    case CalibrationState::kRunning:
      return "RUNNING";
    case CalibrationState::kSucceeded:
      return "SUCCEEDED";
    case CalibrationState::kFailed:
      return "FAILED";
    case CalibrationState::kCancelled:
      return "CANCELLED";
  }
  return "UNKNOWN";
}

absl::Status NotFound(absl::string_view robot_id, absl::string_view id) {
  return absl::NotFoundError(absl::StrCat(CalibrationName(robot_id, id), " not found"));
}


absl::StatusOr<std::optional<CalibrationRow>> FindCalibration(Connection& conn,
                                                              const std::string& robot_id,
                                                              const std::string& id) {
  static const std::string sql = absl::StrCat("SELECT ", kCalibrationColumns,
                                              " FROM calibrations WHERE robot_id = ?1 AND id = ?2");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id).BindText(2, id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return std::nullopt;
  return ReadCalibration(stmt);
}

absl::StatusOr<CalibrationRow> LoadCalibration(Connection& conn, const std::string& robot_id,
                                               const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<CalibrationRow> row,
                                 FindCalibration(conn, robot_id, id));
  if (!row.has_value()) return NotFound(robot_id, id);
  return *std::move(row);
}

// FAILED_PRECONDITION naming the job and its state unless it is in `want`;
// `action` is what was refused ("start", "finish", ...).
absl::Status CheckState(const CalibrationRow& row, CalibrationState want,
                        absl::string_view action) {
  if (row.state == want) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(CalibrationName(row.robot_id, row.id), " is ",
                                                    StateName(row.state), "; only a ",
                                                    StateName(want), " calibration can ", action));
}

// Writes back every column that may change after the create.
absl::Status StoreCalibration(Connection& conn, const CalibrationRow& row) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement update,
      conn.Prepare("UPDATE calibrations SET state = ?3, stage = ?4, progress = ?5, "
                   "start_time_us = ?6, finish_time_us = ?7, error_code = ?8, "
                   "error_message = ?9, attempts = ?10, cancel_requested = ?11, summary = ?12 "
                   "WHERE robot_id = ?1 AND id = ?2"));
  update.BindText(1, row.robot_id)
      .BindText(2, row.id)
      .Bind(3, StateValue(row.state))
      .BindText(4, std::string(pipeline::StageName(row.stage)))
      .Bind(5, row.progress)
      .Bind(6, row.start_time_us)
      .Bind(7, row.finish_time_us)
      .Bind(8, int64_t{row.error_code})
      .BindText(9, row.error_message)
      .Bind(10, int64_t{row.attempts})
      .Bind(11, int64_t{row.cancel_requested ? 1 : 0})
      .BindBlob(12, row.summary);
  CALIB_STORAGE_RETURN_IF_ERROR(update.Run());
  CALIB_CHECK(conn.changes() == 1);
  return absl::OkStatus();
}

// A RUNNING job no worker holds any more: CANCELLED if its cancel was
// requested (honoured rather than re-run), else QUEUED to run again from the
// start (start_time back to 0 like any QUEUED row's; the next start sets it).
void RequeueOrCancel(CalibrationRow* row) {
  if (row->cancel_requested) {
    row->state = CalibrationState::kCancelled;
    row->finish_time_us = NowMicros();
    return;
  }
  row->state = CalibrationState::kQueued;
  row->stage = pipeline::Stage::kQueued;
  row->progress = 0;
  row->start_time_us = 0;
}

absl::StatusOr<std::vector<CalibrationRow>> Collect(Statement& stmt) {
  std::vector<CalibrationRow> rows;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return rows;
    CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, ReadCalibration(stmt));
    rows.push_back(std::move(row));
  }
}

}  // namespace

absl::Status CheckRobotExists(Connection& conn, const std::string& robot_id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt,
                                 conn.Prepare("SELECT 1 FROM robots WHERE id = ?1"));
  stmt.BindText(1, robot_id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return absl::NotFoundError(absl::StrCat(RobotName(robot_id), " not found"));
  return absl::OkStatus();
}

std::string CalibrationName(absl::string_view robot_id, absl::string_view id) {
  return absl::StrCat("calibration \"robots/", robot_id, "/calibrations/", id, "\"");
}

// --- Checks made before queuing -------------------------------------------------

absl::Status ValidateCalibrationState(absl::string_view field, CalibrationState state) {
  const int value = static_cast<int>(state);
  if (value < static_cast<int>(CalibrationState::kQueued) ||
      value > static_cast<int>(CalibrationState::kCancelled)) {
    return absl::InvalidArgumentError(absl::StrCat(field, " is ", value, "; must be 1..5"));
  }
  return absl::OkStatus();
}

absl::Status ValidateProgress(const std::string& robot_id, const std::string& id, double progress) {
  // Written so that NaN fails too.
  if (!(progress >= 0 && progress <= 1)) {
    return absl::InvalidArgumentError(absl::StrFormat("progress of %s is %g; must be in [0, 1]",
                                                      CalibrationName(robot_id, id), progress));
  }
  return absl::OkStatus();
}

absl::Status ValidateFinish(const std::string& robot_id, const std::string& id,
                            CalibrationState final_state, int error_code) {
  if (final_state != CalibrationState::kSucceeded && final_state != CalibrationState::kFailed &&
      final_state != CalibrationState::kCancelled) {
    return absl::InvalidArgumentError(absl::StrCat("final_state of ", CalibrationName(robot_id, id),
                                                   " is ", static_cast<int>(final_state),
                                                   "; must be SUCCEEDED, FAILED or CANCELLED"));
  }
  // A FAILED job with code 0 (OK) would tell the client nothing.
  if (final_state == CalibrationState::kFailed &&
      (error_code < kFirstGrpcErrorCode || error_code > kLastGrpcErrorCode)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "error_code of FAILED ", CalibrationName(robot_id, id), " is ", error_code,
        "; must be a gRPC error code ", kFirstGrpcErrorCode, "..", kLastGrpcErrorCode));
  }
  return absl::OkStatus();
}

// --- Mutations (writer thread) ----------------------------------------------------

absl::StatusOr<CalibrationRow> InsertCalibration(Connection& conn, const CalibrationRow& row) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckRobotExists(conn, row.robot_id));
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<CalibrationRow> stored,
                                 FindCalibration(conn, row.robot_id, row.id));
  if (stored.has_value()) {
    if (!row.request_id.empty() && stored->request_id == row.request_id) return *stored;
    return absl::AlreadyExistsError(
        absl::StrCat(CalibrationName(row.robot_id, row.id), " already exists"));
  }
  // Everything but the identity and the body starts fresh, whatever the
  // caller's row says.
  CalibrationRow created;
  created.robot_id = row.robot_id;
  created.id = row.id;
  created.request_id = row.request_id;
  created.body = row.body;
  created.state = CalibrationState::kQueued;
  created.stage = pipeline::Stage::kQueued;
  created.create_time_us = NowMicros();
  static const std::string sql =
      absl::StrCat("INSERT INTO calibrations (", kCalibrationColumns,
                   ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15)");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement insert, conn.Prepare(sql));
  insert.BindText(1, created.robot_id)
      .BindText(2, created.id)
      .BindText(3, created.request_id)
      .BindBlob(4, created.body)
      .Bind(5, StateValue(created.state))
      .BindText(6, std::string(pipeline::StageName(created.stage)))
      .Bind(7, created.progress)
      .Bind(8, created.create_time_us)
      .Bind(9, created.start_time_us)
      .Bind(10, created.finish_time_us)
      .Bind(11, int64_t{created.error_code})
      .BindText(12, created.error_message)
      .Bind(13, int64_t{created.attempts})
      .Bind(14, int64_t{created.cancel_requested ? 1 : 0})
      .BindBlob(15, created.summary);
  CALIB_STORAGE_RETURN_IF_ERROR(insert.Run());
  return created;
}

absl::StatusOr<CalibrationRow> StartCalibration(Connection& conn, const std::string& robot_id,
                                                const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, LoadCalibration(conn, robot_id, id));
  CALIB_STORAGE_RETURN_IF_ERROR(CheckState(row, CalibrationState::kQueued, "start"));
  row.state = CalibrationState::kRunning;
  row.attempts += 1;
  row.start_time_us = NowMicros();
  row.stage = pipeline::Stage::kLoading;
  row.progress = 0;
  CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  return row;
}

absl::StatusOr<bool> UpdateCalibrationProgress(Connection& conn, const std::string& robot_id,
                                               const std::string& id, pipeline::Stage stage,
                                               double progress) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, LoadCalibration(conn, robot_id, id));
  CALIB_STORAGE_RETURN_IF_ERROR(CheckState(row, CalibrationState::kRunning, "report progress"));
  row.stage = stage;
  row.progress = progress;
  CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  return row.cancel_requested;
}

absl::Status FinishCalibration(Connection& conn, const std::string& robot_id, const std::string& id,
                               const FinishFields& fields) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, LoadCalibration(conn, robot_id, id));
  CALIB_STORAGE_RETURN_IF_ERROR(CheckState(row, CalibrationState::kRunning, "finish"));
  row.state = fields.state;
  row.finish_time_us = NowMicros();
  switch (fields.state) {
    case CalibrationState::kSucceeded:
      row.stage = pipeline::Stage::kDone;
      row.progress = 1;
      row.summary = fields.summary;
      break;
    case CalibrationState::kFailed:
      row.error_code = fields.error_code;
      row.error_message = fields.error_message;
      break;
    default:
      break;
  }
  CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  if (fields.state != CalibrationState::kSucceeded) return absl::OkStatus();
  // Same savepoint as the state change: if this insert fails, the job stays
  // RUNNING, so SUCCEEDED always comes with its result.
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement insert, conn.Prepare("INSERT INTO calibration_results "
                                     "(robot_id, calibration_id, result) VALUES (?1, ?2, ?3)"));
  insert.BindText(1, robot_id).BindText(2, id).BindBlob(3, fields.result);
  return insert.Run();
}

absl::StatusOr<CalibrationRow> CancelCalibration(Connection& conn, const std::string& robot_id,
                                                 const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, LoadCalibration(conn, robot_id, id));
  switch (row.state) {
    case CalibrationState::kQueued:
      // No worker holds it: cancel at once.
      row.state = CalibrationState::kCancelled;
      row.finish_time_us = NowMicros();
      break;
    case CalibrationState::kRunning:
      // Only its worker may end it (it owns the stage and any partial
      // work); it sees the flag at its next progress update.
      if (row.cancel_requested) return row;
      break;
    default:
      return row;  // terminal: nothing left to cancel
  }
  row.cancel_requested = true;
  CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  return row;
}

absl::StatusOr<CalibrationRow> ReleaseCalibration(Connection& conn, const std::string& robot_id,
                                                  const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row, LoadCalibration(conn, robot_id, id));
  CALIB_STORAGE_RETURN_IF_ERROR(CheckState(row, CalibrationState::kRunning, "be released"));
  // The run it was on ended by plan, not by a crash: it does not count.
  row.attempts = std::max(0, row.attempts - 1);
  RequeueOrCancel(&row);
  CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  return row;
}

absl::StatusOr<RecoveredCalibrations> RequeueInterruptedCalibrations(Connection& conn,
                                                                     int max_attempts) {
  if (max_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_attempts = ", max_attempts, ": must be >= 1"));
  }
  static const std::string sql =
      absl::StrCat("SELECT ", kCalibrationColumns, " FROM calibrations WHERE state = ?1");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement select, conn.Prepare(sql));
  select.Bind(1, StateValue(CalibrationState::kRunning));
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::vector<CalibrationRow> rows, Collect(select));
  RecoveredCalibrations recovered;
  for (CalibrationRow& row : rows) {
    if (!row.cancel_requested && row.attempts >= max_attempts) {
      // Every start of this job ended with the process dying under it: run
      // again it would most likely take the server down once more. The stage
      // it died in is the best clue for whoever reads the error.
      row.state = CalibrationState::kFailed;
      row.finish_time_us = NowMicros();
      row.error_code = static_cast<int>(absl::StatusCode::kAborted);
      row.error_message = absl::StrCat("interrupted ", row.attempts, " times; last stage ",
                                       pipeline::StageName(row.stage));
      ++recovered.failed;
    } else {
      ++(row.cancel_requested ? recovered.cancelled : recovered.requeued);
      RequeueOrCancel(&row);
    }
    CALIB_STORAGE_RETURN_IF_ERROR(StoreCalibration(conn, row));
  }
  return recovered;
}

// --- Reads (reader pool) ------------------------------------------------------------

absl::StatusOr<CalibrationRow> GetCalibration(Connection& conn, const std::string& robot_id,
                                              const std::string& id) {
  return LoadCalibration(conn, robot_id, id);
}

absl::StatusOr<std::vector<CalibrationRow>> ListCalibrations(
    Connection& conn, const std::string& robot_id, const std::string& after_id, int limit,
    std::optional<CalibrationState> state) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckRobotExists(conn, robot_id));
  // ?3 = 0 (no state has that value) means "any state".
  static const std::string sql =
      absl::StrCat("SELECT ", kCalibrationColumns,
                   " FROM calibrations WHERE robot_id = ?1 AND id > ?2 AND (?3 = 0 OR state = ?3) "
                   "ORDER BY id LIMIT ?4");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id)
      .BindText(2, after_id)
      .Bind(3, state.has_value() ? StateValue(*state) : int64_t{0})
      .Bind(4, int64_t{limit});
  return Collect(stmt);
}

absl::StatusOr<std::vector<CalibrationRow>> ListCalibrationsInState(Connection& conn,
                                                                    CalibrationState state) {
  // calibrations_by_state yields exactly this order (its entries end with the
  // rowid), so no sort.
  static const std::string sql =
      absl::StrCat("SELECT ", kCalibrationColumns,
                   " FROM calibrations WHERE state = ?1 ORDER BY create_time_us, rowid");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.Bind(1, StateValue(state));
  return Collect(stmt);
}

absl::StatusOr<std::string> GetCalibrationResult(Connection& conn, const std::string& robot_id,
                                                 const std::string& id) {
  // One statement, so the state and the result come from the same snapshot.
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt, conn.Prepare("SELECT c.state, r.result FROM calibrations c "
                                   "LEFT JOIN calibration_results r "
                                   "ON r.robot_id = c.robot_id AND r.calibration_id = c.id "
                                   "WHERE c.robot_id = ?1 AND c.id = ?2"));
  stmt.BindText(1, robot_id).BindText(2, id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return NotFound(robot_id, id);
  const auto state = static_cast<CalibrationState>(stmt.ColumnInt64(0));
  if (stmt.ColumnIsNull(1)) {
    if (state == CalibrationState::kSucceeded) {
      return absl::InternalError(
          absl::StrCat(CalibrationName(robot_id, id), " is SUCCEEDED but has no stored result"));
    }
    return absl::NotFoundError(
        absl::StrCat(CalibrationName(robot_id, id), " has no result: it is ", StateName(state)));
  }
  return stmt.ColumnString(1);
}

}  // namespace calib::storage::internal
