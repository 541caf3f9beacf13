// The SQL behind each Database operation, as plain functions of a
// connection. Mutations run on the writer thread inside a savepoint; reads run
// on a leased reader connection. Input rows are already validated.
#ifndef CALIB_STORAGE_OPS_H_
#define CALIB_STORAGE_OPS_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "storage/database.h"
#include "storage/sqlite.h"

namespace calib::storage::internal {

// Entity names for error messages: `robot "hand-1"`,
// `session "robots/hand-1/sessions/s1"`, `token "tok-1"`.
std::string RobotName(absl::string_view id);
std::string SessionName(absl::string_view robot_id, absl::string_view id);
std::string TokenName(absl::string_view id);
// `calibration "robots/hand-1/calibrations/c1"`.
std::string CalibrationName(absl::string_view robot_id, absl::string_view id);

// NOT_FOUND naming the robot unless it exists (calibration_ops.cc).
absl::Status CheckRobotExists(Connection& conn, const std::string& robot_id);

// Wall-clock time for create/seal timestamps.
int64_t NowMicros();

// --- Robots and sessions (robot_ops.cc) ----------------------------------------
absl::StatusOr<RobotRow> InsertRobot(Connection& conn, const RobotRow& row);
absl::Status DeleteRobot(Connection& conn, const std::string& id, bool force);
absl::StatusOr<RobotRow> GetRobot(Connection& conn, const std::string& id);
absl::StatusOr<std::string> GetModelSnapshot(Connection& conn, const std::string& sha256);
absl::StatusOr<std::vector<RobotRow>> ListRobots(Connection& conn, const std::string& after_id,
                                                 int limit);

absl::StatusOr<SessionRow> InsertSession(Connection& conn, const SessionRow& row);
absl::StatusOr<SessionRow> SealSession(Connection& conn, const std::string& robot_id,
                                       const std::string& id);
absl::Status DeleteSession(Connection& conn, const std::string& robot_id, const std::string& id);
absl::StatusOr<SessionRow> GetSession(Connection& conn, const std::string& robot_id,
                                      const std::string& id);
absl::StatusOr<std::vector<SessionRow>> ListSessions(Connection& conn, const std::string& robot_id,
                                                     const std::string& after_id, int limit);

// --- Batches (batch_ops.cc) -----------------------------------------------------
// OK, or INVALID_ARGUMENT for a batch no session could accept (checked before
// queuing, so the writer never sees it).
absl::Status ValidateBatch(const BatchRow& batch);
// The 64-bit content hash of rows stored before schema version 3 (word-wise
// FNV-1a; still needed to compare a re-sent batch against such a row).
uint64_t LegacyContentHash(absl::string_view bytes);
absl::StatusOr<AppendResult> AppendBatch(Connection& conn, const BatchRow& batch);
absl::StatusOr<UploadStatusRow> GetUploadStatus(Connection& conn, const std::string& robot_id,
                                                const std::string& session_id);
absl::Status ReadBatches(Connection& conn, const std::string& robot_id,
                         const std::string& session_id, int64_t start_seq,
                         const std::function<bool(BatchRow&)>& visit);
absl::StatusOr<std::vector<std::string>> BatchSummaries(Connection& conn,
                                                        const std::string& robot_id,
                                                        const std::string& session_id);

// --- Tokens (token_ops.cc) ------------------------------------------------------
absl::Status InsertToken(Connection& conn, const TokenRow& row);
absl::Status DeleteToken(Connection& conn, const std::string& id);
absl::StatusOr<std::optional<TokenRow>> FindTokenByHash(Connection& conn, const std::string& hash);
absl::StatusOr<std::vector<TokenRow>> ListTokens(Connection& conn);

// --- Active calibration (active_calibration_ops.cc) -------------------------------
absl::StatusOr<ActiveCalibrationChangeRow> SetActiveCalibration(Connection& conn,
                                                                const std::string& robot_id,
                                                                const std::string& calibration_id,
                                                                const std::string& principal,
                                                                const std::string& reason);
absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> GetActiveCalibration(
    Connection& conn, const std::string& robot_id);
absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> ListActiveCalibrationChanges(
    Connection& conn, const std::string& robot_id);

// --- Calibrations (calibration_ops.cc) -------------------------------------------
// INVALID_ARGUMENT naming `field` when `state` is not a CalibrationState.
absl::Status ValidateCalibrationState(absl::string_view field, CalibrationState state);
// The checks of UpdateCalibrationProgress / FinishCalibration made before
// queuing (see database.h).
absl::Status ValidateProgress(const std::string& robot_id, const std::string& id, double progress);
absl::Status ValidateFinish(const std::string& robot_id, const std::string& id,
                            CalibrationState final_state, int error_code);

absl::StatusOr<CalibrationRow> InsertCalibration(Connection& conn, const CalibrationRow& row);
absl::StatusOr<CalibrationRow> GetCalibration(Connection& conn, const std::string& robot_id,
                                              const std::string& id);
absl::StatusOr<std::vector<CalibrationRow>> ListCalibrations(Connection& conn,
                                                             const std::string& robot_id,
                                                             const std::string& after_id, int limit,
                                                             std::optional<CalibrationState> state);
absl::StatusOr<std::vector<CalibrationRow>> ListCalibrationsInState(Connection& conn,
                                                                    CalibrationState state);
absl::StatusOr<CalibrationRow> StartCalibration(Connection& conn, const std::string& robot_id,
                                                const std::string& id);
absl::StatusOr<bool> UpdateCalibrationProgress(Connection& conn, const std::string& robot_id,
                                               const std::string& id, pipeline::Stage stage,
                                               double progress);
// What FinishCalibration stores besides the state.
struct FinishFields {
  CalibrationState state = CalibrationState::kSucceeded;
  int error_code = 0;
  std::string error_message;
  std::string result;
  std::string summary;
};
absl::Status FinishCalibration(Connection& conn, const std::string& robot_id, const std::string& id,
                               const FinishFields& fields);
absl::StatusOr<CalibrationRow> CancelCalibration(Connection& conn, const std::string& robot_id,
                                                 const std::string& id);
absl::StatusOr<CalibrationRow> ReleaseCalibration(Connection& conn, const std::string& robot_id,
                                                  const std::string& id);
absl::StatusOr<RecoveredCalibrations> RequeueInterruptedCalibrations(Connection& conn,
                                                                     int max_attempts);
absl::StatusOr<std::string> GetCalibrationResult(Connection& conn, const std::string& robot_id,
                                                 const std::string& id);

}  // namespace calib::storage::internal

#endif  // CALIB_STORAGE_OPS_H_
