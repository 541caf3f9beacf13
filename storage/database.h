// calib's durable store: robots, sessions, sample batches, API tokens and
// calibration jobs with their results, in one SQLite file.
//
// Design:
//  * WAL mode, synchronous=FULL: a commit that returned is on disk.
//  * One writer thread owns the only write connection. Every mutation is a
//    closure queued to it; the writer coalesces whatever is queued (bounded by
//    Options::max_coalesced_*) into one transaction, with a SAVEPOINT per
//    closure so a failing closure rolls back only itself. Callers get a future
//    that resolves after the transaction is durably committed.
//  * Readers use a small pool of separate read-only connections, so reads
//    never wait behind the writer (WAL snapshots).
//  * The schema is versioned (PRAGMA user_version); migrations run at Open().
//  * Samples are stored as one BLOB per batch (the serialized column-layout
//    batch), never a row per marker or frame.
//
// The store knows nothing of protobuf: robot, session and calibration bodies,
// batch payloads and summaries, and calibration results are opaque bytes
// owned by the server.
//
// Example:
//   auto db = calib::storage::Database::Open({.path = "/var/lib/calib/calib.db"});
//   if (!db.ok()) return db.status();
//   auto robot = (*db)->CreateRobot({.id = "hand-1", .body = bytes}).get();
#ifndef CALIB_STORAGE_DATABASE_H_
#define CALIB_STORAGE_DATABASE_H_

#include <cstdint>
#include <functional>
#include <atomic>
#include <functional>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "calib/pipeline/stage.h"

namespace calib::storage {

struct Options {
  // Path of the SQLite file; created (with its directory's WAL/SHM files) if
  // missing. Must be non-empty and a file (not ":memory:").
  std::string path;
  // Read-only connections in the reader pool (>= 1).
  int reader_connections = 4;
  // Most closures coalesced into one write transaction (>= 1).
  int max_coalesced_writes = 64;
  // Stop coalescing once the queued payload bytes reach this (>= 1).
  int64_t max_coalesced_bytes = 64 << 20;
  // How long a connection waits on a lock before SQLITE_BUSY (>= 0 ms).
  int busy_timeout_ms = 10000;
  // If set, runs first on the writer thread (calibd lowers its scheduling
  // priority there: server/thread_priority.h).
  std::function<void()> writer_thread_start = nullptr;

  // OK, or INVALID_ARGUMENT naming the field, its value and the rule.
  absl::Status Validate() const;
};

struct RobotRow {
  std::string id;              // "hand-1" (the {robot} of robots/{robot})
  std::string request_id = "";      // idempotency key of the create, may be empty
  std::string body;            // serialized calib.v1.Robot, opaque here
  int64_t create_time_us = 0;  // set by CreateRobot
  // The robot's model snapshot: its content hash (64 hex digits), or empty
  // for a robot created before snapshots (schema version 4).
  std::string model_sha256 = "";
  // CreateRobot only (empty when read): the snapshot's body, stored under
  // model_sha256 unless a snapshot with that hash is stored already (the
  // hash is of the content, so it is the same snapshot).
  std::string model_snapshot = "";
};

enum class SessionState : int { kOpen = 1, kSealed = 2 };

struct SessionRow {
  std::string robot_id;
  std::string id;
  std::string request_id = "";
  std::string body;  // serialized calib.v1.Session (kind, fingertips, ...)
  SessionState state = SessionState::kOpen;
  int64_t create_time_us = 0;  // set by CreateSession
  int64_t seal_time_us = 0;    // set by SealSession
};

// One sequence-numbered batch of samples as stored.
struct BatchRow {
  std::string robot_id;
  std::string session_id;
  int64_t seq = 0;
  std::string payload;        // serialized batch, opaque here
  std::string summary;        // small per-batch stats record, opaque here
  // SHA-256 of the payload, 32 raw bytes: tells a duplicate from a clash.
  // A row stored before schema version 3 has a 64-bit hash instead (word-wise
  // FNV-1a of the payload), which ReadBatches returns as 8 big-endian bytes
  // and a re-sent batch is compared against: the length tells the kind.
  std::string content_hash;
  int64_t mocap_frames = 0;
  int64_t sensor_samples = 0;
  // Timestamps of the first/last frame of each stream; ignored when the
  // stream's count is 0.
  double mocap_first_s = 0, mocap_last_s = 0;
  double sensor_first_s = 0, sensor_last_s = 0;
};

struct AppendResult {
  bool duplicate = false;  // seq was already stored with the same hash
  int64_t seq = 0;
  // Session totals after this batch.
  int64_t mocap_frames = 0;
  int64_t sensor_samples = 0;
};

// The appends of one upload stream, in the order they were queued. Once one
// of them is refused (its own checks, or its transaction's commit failed),
// every later append of the chain is refused too, FAILED_PRECONDITION naming
// the refused seq, and stores nothing: a stream never has a batch stored
// behind one it was told was refused. Shared by the caller and the queued
// appends; only the writer thread changes it after construction.
class AppendChain {
 public:
  // -1 while every append so far was stored.
  int64_t refused_seq() const { return refused_seq_.load(); }

  // The chain's internals, used by Database::AppendBatch: each append takes
  // the next position when it is queued; an append is refused when one
  // queued before it (a lower position) was refused.
  int64_t TakePosition() { return next_position_.fetch_add(1); }
  bool RefusedBefore(int64_t position) const { return refused_position_.load() < position; }
  void Refuse(int64_t position, int64_t seq) {
    int64_t current = refused_position_.load();
    while (position < current && !refused_position_.compare_exchange_weak(current, position)) {
    }
    if (position <= refused_position_.load()) {
      int64_t none = -1;
      refused_seq_.compare_exchange_strong(none, seq);
    }
  }

 private:
  std::atomic<int64_t> next_position_{0};
  std::atomic<int64_t> refused_position_{INT64_MAX};
  std::atomic<int64_t> refused_seq_{-1};
};

struct UploadStatusRow {
  int64_t next_seq = 0;  // = number of stored batches (seqs have no gaps)
  int64_t batches = 0;
  int64_t mocap_frames = 0;
  int64_t sensor_samples = 0;
  int64_t stored_bytes = 0;
  double last_mocap_s = 0;   // 0 when no mocap frame is stored
  double last_sensor_s = 0;  // 0 when no sensor sample is stored
  SessionState state = SessionState::kOpen;
};

enum class Role : int { kAdmin = 1, kRobot = 2, kReader = 3 };

struct TokenRow {
  std::string id;    // short public id, e.g. "tok-3f9a1c"
  std::string hash;  // hex SHA-256 of the secret; the secret is never stored
  Role role = Role::kReader;
  std::string robot_id;  // for Role::kRobot: the only robot it may touch
  std::string label;     // free text
  int64_t create_time_us = 0;
};

enum class CalibrationState : int {
  kQueued = 1,
  kRunning = 2,
  kSucceeded = 3,  // terminal
  kFailed = 4,     // terminal
  kCancelled = 5,  // terminal
};

// A calibration job. Its lifecycle:
//   QUEUED --Start--> RUNNING --Finish--> SUCCEEDED | FAILED | CANCELLED
//   QUEUED --Cancel--> CANCELLED
//   RUNNING --RequeueInterrupted (start-up, after a crash)--> QUEUED
//                                  (or FAILED when interrupted too often)
struct CalibrationRow {
  std::string robot_id;
  std::string id;
  std::string request_id;  // idempotency key of the create, may be empty
  std::string body;        // serialized calib.v1.Calibration (sessions, options), opaque
  CalibrationState state = CalibrationState::kQueued;
  // Stored as its name (pipeline::StageName); a name that does not parse
  // back makes the row INTERNAL (corrupt).
  pipeline::Stage stage = pipeline::Stage::kQueued;
  double progress = 0;  // [0, 1]
  int64_t create_time_us = 0, start_time_us = 0, finish_time_us = 0;
  int error_code = 0;  // gRPC code number when FAILED
  std::string error_message;
  int attempts = 0;  // times a worker started it
  bool cancel_requested = false;
  // Small digest of the result (a serialized calib.v1.CalibrationSummary),
  // set with SUCCEEDED, opaque; lets lists show it without the whole result.
  std::string summary;
};

// One change of a robot's active calibration (SetActiveCalibration). Ids are
// calibration ids of the robot; "" means none (the manual tables).
struct ActiveCalibrationChangeRow {
  std::string robot_id;
  int64_t change_id = 0;  // 1, 2, ... per robot; set by the database
  int64_t time_us = 0;    // set by the database
  std::string principal = "";
  std::string from_id = "";
  std::string to_id = "";
  std::string reason = "";
  // Not stored: true when SetActiveCalibration recorded this change, false
  // when it returned the existing one (the calibration was already active).
  bool recorded = false;
};

// What RequeueInterruptedCalibrations did with the RUNNING rows it found.
struct RecoveredCalibrations {
  int requeued = 0;
  int cancelled = 0;
  int failed = 0;  // interrupted max_attempts times
};

class Database {
 public:
  // Opens (creating if needed) the database, applies migrations and starts the
  // writer thread. The file and its -wal and -shm are made owner-only (0600).
  // INVALID_ARGUMENT for bad options; UNAVAILABLE/INTERNAL with
  // the path and SQLite's message when the file cannot be opened or migrated;
  // FAILED_PRECONDITION, without changing its contents, when its schema version is
  // newer than this build's (written by a newer calib).
  static absl::StatusOr<std::unique_ptr<Database>> Open(const Options& options);

  // Drains the write queue (every queued closure is committed or failed),
  // then stops the writer and closes all connections.
  ~Database();

  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // --- Robots ---------------------------------------------------------------
  // ALREADY_EXISTS if the id is taken, unless the stored row has the same
  // non-empty request_id: then the stored row is returned (idempotent retry).
  // INVALID_ARGUMENT for an empty id.
  std::future<absl::StatusOr<RobotRow>> CreateRobot(RobotRow row);
  // NOT_FOUND naming the robot when absent.
  absl::StatusOr<RobotRow> GetRobot(const std::string& id);
  // Robots with id > after_id in id order, at most `limit` (INVALID_ARGUMENT
  // when negative).
  absl::StatusOr<std::vector<RobotRow>> ListRobots(const std::string& after_id, int limit);
  // NOT_FOUND when absent; FAILED_PRECONDITION when it has sessions or
  // calibrations and !force; with force, its sessions, batches, calibrations
  // and results go too. Its robot tokens always go, in the same transaction,
  // so they cannot reach a later robot created under the same id.
  std::future<absl::Status> DeleteRobot(const std::string& id, bool force);
  // The body of the model snapshot stored under `sha256` (RobotRow). Stored
  // snapshots never change; one goes when the last robot using it does.
  // NOT_FOUND when absent.
  absl::StatusOr<std::string> GetModelSnapshot(const std::string& sha256);

  // --- Sessions -------------------------------------------------------------
  // NOT_FOUND if the robot is absent; ALREADY_EXISTS / idempotent retry as for
  // robots (request_id is scoped to the robot).
  std::future<absl::StatusOr<SessionRow>> CreateSession(SessionRow row);
  // NOT_FOUND naming the session when absent.
  absl::StatusOr<SessionRow> GetSession(const std::string& robot_id, const std::string& id);
  // As ListRobots, within one robot; NOT_FOUND if the robot is absent.
  absl::StatusOr<std::vector<SessionRow>> ListSessions(const std::string& robot_id,
                                                       const std::string& after_id, int limit);
  // Seals an OPEN session (sealing a sealed one is a no-op returning it).
  // Ordered with uploads: batches queued before the seal are committed first.
  std::future<absl::StatusOr<SessionRow>> SealSession(const std::string& robot_id,
                                                      const std::string& id);
  std::future<absl::Status> DeleteSession(const std::string& robot_id, const std::string& id);

  // --- Samples --------------------------------------------------------------
  // Queues a batch. The writer, inside the transaction, checks in this order:
  //  * session exists (NOT_FOUND) and is OPEN (FAILED_PRECONDITION "sealed");
  //  * content_hash not 32 bytes -> INVALID_ARGUMENT;
  //  * seq already stored: same content_hash -> duplicate, nothing written;
  //    different -> ALREADY_EXISTS naming the seq;
  //  * seq != next_seq -> FAILED_PRECONDITION naming the expected seq;
  //  * a stream's first timestamp earlier than that stream's last stored one
  //    -> INVALID_ARGUMENT naming the batch, stream and both timestamps.
  // A rejected batch stores nothing. The future resolves after the commit.
  // A malformed row (empty ids, negative seq or count, a non-empty stream with
  // non-finite or first > last timestamps) is INVALID_ARGUMENT at once, unqueued.
  // A stream with count 0 stores zero timestamps.
  std::future<absl::StatusOr<AppendResult>> AppendBatch(BatchRow batch);
  // The same, as part of `chain` (see AppendChain; nullptr for none), with
  // the result handed to `done` on the writer thread after the commit (at
  // once on the caller's thread for a malformed row). `done` must not block.
  using AppendDone = std::function<void(absl::StatusOr<AppendResult>)>;
  void AppendBatch(BatchRow batch, std::shared_ptr<AppendChain> chain, AppendDone done);
  // NOT_FOUND naming the session when absent. stored_bytes counts payload and
  // summary bytes.
  absl::StatusOr<UploadStatusRow> GetUploadStatus(const std::string& robot_id,
                                                  const std::string& session_id);
  // Calls `visit` for each batch with seq >= start_seq, in seq order, until it
  // returns false. Reads in a single snapshot. NOT_FOUND naming the session
  // when absent. `visit` runs while holding one of the reader connections (and
  // its snapshot, which holds back WAL checkpoints): a slow visitor, e.g. one
  // streaming to a slow client, keeps that connection from other reads.
  absl::Status ReadBatches(const std::string& robot_id, const std::string& session_id,
                           int64_t start_seq, const std::function<bool(BatchRow&)>& visit);
  // Every stored batch's summary, in seq order (the server aggregates stats).
  // NOT_FOUND naming the session when absent.
  absl::StatusOr<std::vector<std::string>> BatchSummaries(const std::string& robot_id,
                                                          const std::string& session_id);

  // --- Tokens ---------------------------------------------------------------
  // ALREADY_EXISTS when the id or the hash is taken; INVALID_ARGUMENT for an
  // empty id or hash or an unknown role. create_time_us 0 means "now".
  std::future<absl::Status> CreateToken(TokenRow row);
  // nullopt when no token has that hash.
  absl::StatusOr<std::optional<TokenRow>> FindTokenByHash(const std::string& hash);
  absl::StatusOr<std::vector<TokenRow>> ListTokens();
  // NOT_FOUND when absent.
  std::future<absl::Status> RevokeToken(const std::string& id);

  // --- Active calibration -------------------------------------------------------
  // Makes `calibration_id` (a SUCCEEDED calibration of the robot; "" for
  // none) the robot's active calibration and records the change with
  // `principal` and `reason`. NOT_FOUND for an unknown robot or calibration;
  // FAILED_PRECONDITION naming the state for a calibration that is not
  // SUCCEEDED. When it is already the active one nothing is recorded and the
  // change that made it active is returned (change_id 0 when it never was:
  // "" on a robot without changes).
  std::future<absl::StatusOr<ActiveCalibrationChangeRow>> SetActiveCalibration(
      const std::string& robot_id, const std::string& calibration_id,
      const std::string& principal, const std::string& reason);
  // The robot's latest change (nullopt: none ever, the manual tables are in
  // use); NOT_FOUND for an unknown robot.
  absl::StatusOr<std::optional<ActiveCalibrationChangeRow>> GetActiveCalibration(
      const std::string& robot_id);
  // Every change, oldest first; NOT_FOUND for an unknown robot.
  absl::StatusOr<std::vector<ActiveCalibrationChangeRow>> ListActiveCalibrationChanges(
      const std::string& robot_id);

  // --- Calibrations ---------------------------------------------------------
  // Calibration ids are scoped to their robot. Unless stated otherwise, the
  // mutations are NOT_FOUND naming the calibration when it is absent, and a
  // transition from a state that does not allow it is FAILED_PRECONDITION
  // naming the calibration and its state (the row is left unchanged).

  // Stores a QUEUED job: only robot_id, id, request_id and body are taken from
  // `row`; stage is "queued" and create_time_us is set by the store, the rest
  // zero. INVALID_ARGUMENT for an empty robot_id or id; NOT_FOUND if the robot
  // is absent; ALREADY_EXISTS if the id is taken, unless the stored row has
  // the same non-empty request_id: then the stored row, as it is now, is
  // returned (idempotent retry).
  std::future<absl::StatusOr<CalibrationRow>> CreateCalibration(CalibrationRow row);
  // NOT_FOUND naming the calibration when absent.
  absl::StatusOr<CalibrationRow> GetCalibration(const std::string& robot_id, const std::string& id);
  // The robot's calibrations with id > after_id in id order, at most `limit`
  // (INVALID_ARGUMENT when negative), only those in `state` unless nullopt.
  // NOT_FOUND if the robot is absent; INVALID_ARGUMENT for an unknown state.
  absl::StatusOr<std::vector<CalibrationRow>> ListCalibrations(
      const std::string& robot_id, const std::string& after_id, int limit,
      std::optional<CalibrationState> state);
  // Every calibration in `state` over all robots, oldest create_time first
  // (ties in creation order): the scheduler's queue view. INVALID_ARGUMENT
  // for an unknown state.
  absl::StatusOr<std::vector<CalibrationRow>> ListCalibrationsInState(CalibrationState state);
  // A worker takes the job: QUEUED -> RUNNING, attempts += 1, start_time now,
  // stage "loading", progress 0. Returns the updated row. FAILED_PRECONDITION
  // when not QUEUED (e.g. cancelled meanwhile, or another worker took it).
  std::future<absl::StatusOr<CalibrationRow>> StartCalibration(const std::string& robot_id,
                                                               const std::string& id);
  // Records a RUNNING job's stage and progress and returns whether a cancel
  // was requested, so the worker learns it with the write it makes anyway.
  // INVALID_ARGUMENT at once for a progress outside [0, 1];
  // FAILED_PRECONDITION when not RUNNING.
  std::future<absl::StatusOr<bool>> UpdateCalibrationProgress(const std::string& robot_id,
                                                              const std::string& id,
                                                              pipeline::Stage stage,
                                                              double progress);
  // Ends a RUNNING job (FAILED_PRECONDITION otherwise) with finish_time now:
  //  * SUCCEEDED: stage "done", progress 1; `result` goes to the results table
  //    and `summary` to the row, in the same transaction as the state change,
  //    so a reader never sees SUCCEEDED without its result.
  //  * FAILED: error_code (a gRPC code, 1..16) and error_message are stored;
  //    stage and progress stay where the job failed.
  //  * CANCELLED: stage and progress stay where the worker stopped.
  // Error fields are ignored unless FAILED, result and summary unless
  // SUCCEEDED. A pending cancel request does not prevent SUCCEEDED or FAILED
  // (the worker may have finished before noticing it). INVALID_ARGUMENT at
  // once for a non-terminal final_state, or FAILED with error_code outside
  // 1..16.
  std::future<absl::Status> FinishCalibration(const std::string& robot_id, const std::string& id,
                                              CalibrationState final_state, int error_code,
                                              const std::string& error_message,
                                              const std::string& result,
                                              const std::string& summary = "");
  // QUEUED -> CANCELLED at once (finish_time now); RUNNING -> stays RUNNING
  // with cancel_requested (its worker learns it from UpdateCalibrationProgress
  // and finishes it as CANCELLED); terminal -> unchanged. Idempotent. Returns
  // the row after the change.
  std::future<absl::StatusOr<CalibrationRow>> CancelCalibration(const std::string& robot_id,
                                                                const std::string& id);
  // Start-up recovery after a crash, before any worker runs (it takes every
  // RUNNING row as orphaned), one row at a time:
  //  - with cancel_requested: CANCELLED (finish_time now);
  //  - started max_attempts (>= 1) times or more, i.e. every start of it was
  //    interrupted: FAILED with ABORTED and "interrupted N times; last stage
  //    S" (S the stage it was in), so a job that crashes the process cannot
  //    crash-loop it;
  //  - otherwise back to QUEUED (stage "queued", progress 0, start_time 0;
  //    attempts kept, so the next start counts the retry).
  // INVALID_ARGUMENT for max_attempts < 1. Returns how many went each way.
  std::future<absl::StatusOr<RecoveredCalibrations>> RequeueInterruptedCalibrations(
      int max_attempts);
  // A graceful shutdown interrupted the RUNNING job: back to QUEUED as
  // recovery would (CANCELLED if its cancel was requested), but with the
  // attempt it was on given back, so planned restarts never count towards
  // the max_attempts above; only runs the process died in do. Returns the
  // row after the change; FAILED_PRECONDITION if it is not RUNNING.
  std::future<absl::StatusOr<CalibrationRow>> ReleaseCalibration(const std::string& robot_id,
                                                                 const std::string& id);
  // The stored result bytes of a SUCCEEDED calibration. NOT_FOUND naming the
  // calibration when it is absent or has no result (any other state).
  absl::StatusOr<std::string> GetCalibrationResult(const std::string& robot_id,
                                                   const std::string& id);

  // Every mutation's future: its own error if it was rejected; else, if the
  // shared transaction's COMMIT failed, SQLite's error (nothing was stored).
  // SQLITE_BUSY past busy_timeout_ms (another process holding the write lock)
  // is UNAVAILABLE.

  // Blocks until everything queued so far is committed (tests, shutdown).
  void Flush();

 private:
  class Impl;
  explicit Database(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace calib::storage

#endif  // CALIB_STORAGE_DATABASE_H_
