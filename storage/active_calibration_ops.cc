// The active calibration of each robot, kept as its history of changes
// (table active_calibration_changes, migrations.cc version 5).
#include "absl/strings/str_cat.h"
#include "storage/ops.h"
#include "storage/sqlite.h"

namespace calib::storage::internal {
namespace {

constexpr absl::string_view kChangeColumns =
    "robot_id, change_id, time_us, principal, from_id, to_id, reason";

ActiveCalibrationChangeRow ReadChange(const Statement& stmt) {
  return ActiveCalibrationChangeRow{.robot_id = stmt.ColumnString(0),
                                    .change_id = stmt.ColumnInt64(1),
                                    .time_us = stmt.ColumnInt64(2),
                                    .principal = stmt.ColumnString(3),
                                    .from_id = stmt.ColumnString(4),
                                    .to_id = stmt.ColumnString(5),
                                    .reason = stmt.ColumnString(6)};
}

absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> LatestChange(
    Connection& conn, const std::string& robot_id) {
  static const std::string sql =
      absl::StrCat("SELECT ", kChangeColumns,
                   " FROM active_calibration_changes WHERE robot_id = ?1 "
                   "ORDER BY change_id DESC LIMIT 1");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return std::nullopt;
  return ReadChange(stmt);
}

}  // namespace

absl::StatusOr<ActiveCalibrationChangeRow> SetActiveCalibration(Connection& conn,
                                                                const std::string& robot_id,
                                                                const std::string& calibration_id,
                                                                const std::string& principal,
                                                                const std::string& reason) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckRobotExists(conn, robot_id));
  if (!calibration_id.empty()) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(CalibrationRow row,
                                   GetCalibration(conn, robot_id, calibration_id));
    if (row.state != CalibrationState::kSucceeded) {
      return absl::FailedPreconditionError(
          absl::StrCat(CalibrationName(robot_id, calibration_id),
                       " has not succeeded; only a SUCCEEDED calibration can be active"));
    }
  }
  CALIB_STORAGE_ASSIGN_OR_RETURN(std::optional<ActiveCalibrationChangeRow> latest,
                                 LatestChange(conn, robot_id));
  const std::string current = latest.has_value() ? latest->to_id : "";
  if (current == calibration_id) {
    if (latest.has_value()) return *latest;
    return ActiveCalibrationChangeRow{.robot_id = robot_id};  // never set: none
  }
  ActiveCalibrationChangeRow change{.robot_id = robot_id,
                                    .change_id = latest.has_value() ? latest->change_id + 1 : 1,
                                    .time_us = NowMicros(),
                                    .principal = principal,
                                    .from_id = current,
                                    .to_id = calibration_id,
                                    .reason = reason,
                                    .recorded = true};
  static const std::string sql = absl::StrCat("INSERT INTO active_calibration_changes(",
                                              kChangeColumns, ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement insert, conn.Prepare(sql));
  insert.BindText(1, change.robot_id)
      .Bind(2, change.change_id)
      .Bind(3, change.time_us)
      .BindText(4, change.principal)
      .BindText(5, change.from_id)
      .BindText(6, change.to_id)
      .BindText(7, change.reason);
  CALIB_STORAGE_RETURN_IF_ERROR(insert.Run());
  return change;
}

absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> GetActiveCalibration(
    Connection& conn, const std::string& robot_id) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckRobotExists(conn, robot_id));
  return LatestChange(conn, robot_id);
}

absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> ListActiveCalibrationChanges(
    Connection& conn, const std::string& robot_id) {
  CALIB_STORAGE_RETURN_IF_ERROR(CheckRobotExists(conn, robot_id));
  static const std::string sql =
      absl::StrCat("SELECT ", kChangeColumns,
                   " FROM active_calibration_changes WHERE robot_id = ?1 ORDER BY change_id");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, robot_id);
  std::vector<ActiveCalibrationChangeRow> changes;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool row, stmt.Step());
    if (!row) break;
    changes.push_back(ReadChange(stmt));
  }
  return changes;
}

}  // namespace calib::storage::internal
