// Sample batches and their per-session counters.
#include <cmath>
#include <cstring>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "calib/check.h"
#include "storage/ops.h"

namespace calib::storage::internal {
namespace {

// A session's state and running totals, as AppendBatch and GetUploadStatus
// need them.
struct Counters {
  SessionState state = SessionState::kOpen;
  int64_t next_seq = 0;
  int64_t mocap_frames = 0;
  int64_t sensor_samples = 0;
  int64_t stored_bytes = 0;
  std::optional<double> last_mocap_s;   // unset until a mocap frame is stored
  std::optional<double> last_sensor_s;  // unset until a sensor sample is stored
};

// The session's counters; NOT_FOUND naming the session when absent.
absl::StatusOr<Counters> ReadCounters(Connection& conn, const std::string& robot_id,
                                      const std::string& session_id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt, conn.Prepare("SELECT s.state, c.next_seq, c.mocap_frames, c.sensor_samples, "
                                   "c.stored_bytes, c.last_mocap_s, c.last_sensor_s "
                                   "FROM sessions s LEFT JOIN session_counters c "
                                   "ON c.robot_id = s.robot_id AND c.session_id = s.id "
                                   "WHERE s.robot_id = ?1 AND s.id = ?2"));
  stmt.BindText(1, robot_id).BindText(2, session_id);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) {
    return absl::NotFoundError(absl::StrCat(SessionName(robot_id, session_id), " not found"));
  }
  if (stmt.ColumnIsNull(1)) {
    return absl::InternalError(
        absl::StrCat(SessionName(robot_id, session_id), " has no counters row"));
  }
  Counters counters{.state = static_cast<SessionState>(stmt.ColumnInt64(0)),
                    .next_seq = stmt.ColumnInt64(1),
                    .mocap_frames = stmt.ColumnInt64(2),
                    .sensor_samples = stmt.ColumnInt64(3),
                    .stored_bytes = stmt.ColumnInt64(4),
                    .last_mocap_s = std::nullopt,
                    .last_sensor_s = std::nullopt};
  if (!stmt.ColumnIsNull(5)) counters.last_mocap_s = stmt.ColumnDouble(5);
  if (!stmt.ColumnIsNull(6)) counters.last_sensor_s = stmt.ColumnDouble(6);
  return counters;
}

// INVALID_ARGUMENT when a non-empty stream's first timestamp is earlier than
// the last one the session stored for that stream.
absl::Status CheckMonotonic(const BatchRow& batch, absl::string_view stream, int64_t count,
                            double first_s, const std::optional<double>& last_stored_s) {
  if (count == 0 || !last_stored_s.has_value() || first_s >= *last_stored_s) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "batch %d of %s: %s stream starts at %.6f s, earlier than its last stored timestamp %.6f s",
      batch.seq, SessionName(batch.robot_id, batch.session_id), stream, first_s, *last_stored_s));
}

// INVALID_ARGUMENT when a stream's count or timestamps are malformed.
absl::Status CheckStream(const BatchRow& batch, absl::string_view stream, int64_t count,
                         double first_s, double last_s) {
  std::string what = absl::StrCat("batch ", batch.seq, " of ",
                                  SessionName(batch.robot_id, batch.session_id), ": ", stream);
  if (count < 0) {
    return absl::InvalidArgumentError(absl::StrCat(what, " count is ", count, "; must be >= 0"));
  }
  if (count == 0) return absl::OkStatus();
  if (!std::isfinite(first_s) || !std::isfinite(last_s)) {
    return absl::InvalidArgumentError(absl::StrCat(what, " timestamps must be finite"));
  }
  if (first_s > last_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s first timestamp %.6f s is after its last %.6f s", what, first_s, last_s));
  }
  return absl::OkStatus();
}

// SHA-256 digests are 32 bytes.
constexpr size_t kContentHashBytes = 32;

// A legacy 64-bit hash as the 8 big-endian bytes BatchRow carries.
std::string LegacyHashBytes(uint64_t hash) {
  std::string bytes(8, '\0');
  for (int i = 0; i < 8; ++i) bytes[i] = static_cast<char>(hash >> (56 - 8 * i));
  return bytes;
}

// A few leading bytes of a hash, in hex, for messages.
std::string HashPrefix(absl::string_view hash) {
  return absl::StrCat(absl::BytesToHexString(hash.substr(0, 8)), "...");
}

}  // namespace

uint64_t LegacyContentHash(absl::string_view bytes) {
  // Released in schema versions 1-2; must never change.
  constexpr uint64_t kPrime = 1099511628211ULL;
  uint64_t hash = 1469598103934665603ULL;
  size_t i = 0;
  for (; i + 8 <= bytes.size(); i += 8) {
    uint64_t word;
    std::memcpy(&word, bytes.data() + i, 8);
    hash = (hash ^ word) * kPrime;
    hash ^= hash >> 29;
  }
  for (; i < bytes.size(); ++i) hash = (hash ^ static_cast<unsigned char>(bytes[i])) * kPrime;
  return hash ^ bytes.size();
}

absl::Status ValidateBatch(const BatchRow& batch) {
  if (batch.robot_id.empty() || batch.session_id.empty()) {
    return absl::InvalidArgumentError("batch robot_id and session_id must be non-empty");
  }
  if (batch.seq < 0) {
    return absl::InvalidArgumentError(absl::StrCat("batch seq is ", batch.seq, " for ",
                                                   SessionName(batch.robot_id, batch.session_id),
                                                   "; must be >= 0"));
  }
  if (batch.content_hash.size() != kContentHashBytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "batch ", batch.seq, " of ", SessionName(batch.robot_id, batch.session_id),
        ": content_hash has ", batch.content_hash.size(), " bytes; must be a SHA-256 (32 bytes)"));
  }
  CALIB_STORAGE_RETURN_IF_ERROR(
      CheckStream(batch, "mocap", batch.mocap_frames, batch.mocap_first_s, batch.mocap_last_s));
  return CheckStream(batch, "sensors", batch.sensor_samples, batch.sensor_first_s,
                     batch.sensor_last_s);
}

absl::StatusOr<AppendResult> AppendBatch(Connection& conn, const BatchRow& batch) {
  const std::string& robot_id = batch.robot_id;
  const std::string& session_id = batch.session_id;
  CALIB_STORAGE_ASSIGN_OR_RETURN(Counters counters, ReadCounters(conn, robot_id, session_id));
  if (counters.state != SessionState::kOpen) {
    return absl::FailedPreconditionError(absl::StrCat(
        SessionName(robot_id, session_id), " is sealed; batch ", batch.seq, " not accepted"));
  }

  // A seq below next_seq is stored (seqs have no gaps): same content is a
  // retried upload, different content a client bug.
  if (batch.seq < counters.next_seq) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(
        Statement stmt, conn.Prepare("SELECT content_hash, content_sha256 FROM batches "
                                     "WHERE robot_id = ?1 AND session_id = ?2 AND seq = ?3"));
    stmt.BindText(1, robot_id).BindText(2, session_id).Bind(3, batch.seq);
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
    if (!found) {
      return absl::InternalError(absl::StrCat("batch ", batch.seq, " of ",
                                              SessionName(robot_id, session_id),
                                              " is missing (next seq is ", counters.next_seq, ")"));
    }
    // A row from before schema 3 has no SHA-256: compare by its own hash.
    bool same;
    std::string stored, got;
    if (stmt.ColumnIsNull(1)) {
      const uint64_t stored_hash = static_cast<uint64_t>(stmt.ColumnInt64(0));
      const uint64_t legacy = LegacyContentHash(batch.payload);
      same = stored_hash == legacy;
      stored = absl::StrFormat("fnv64 %016x", stored_hash);
      got = absl::StrFormat("%016x", legacy);
    } else {
      const std::string stored_sha = stmt.ColumnString(1);
      same = stored_sha == batch.content_hash;
      stored = absl::StrCat("sha256 ", HashPrefix(stored_sha));
      got = HashPrefix(batch.content_hash);
    }
    if (!same) {
      return absl::AlreadyExistsError(absl::StrFormat(
          "batch %d of %s is already stored with different content (%s, got %s)", batch.seq,
          SessionName(robot_id, session_id), stored, got));
    }
    return AppendResult{.duplicate = true,
                        .seq = batch.seq,
                        .mocap_frames = counters.mocap_frames,
                        .sensor_samples = counters.sensor_samples};
  }
  if (batch.seq != counters.next_seq) {
    return absl::FailedPreconditionError(absl::StrCat(SessionName(robot_id, session_id),
                                                      " expects batch seq ", counters.next_seq,
                                                      " next, got ", batch.seq));
  }
  CALIB_STORAGE_RETURN_IF_ERROR(CheckMonotonic(batch, "mocap", batch.mocap_frames,
                                               batch.mocap_first_s, counters.last_mocap_s));
  CALIB_STORAGE_RETURN_IF_ERROR(CheckMonotonic(batch, "sensors", batch.sensor_samples,
                                               batch.sensor_first_s, counters.last_sensor_s));

  // Timestamps of an empty stream are meaningless; store zeros so garbage
  // (e.g. NaN, which SQLite turns into NULL) never reaches the table.
  const bool has_mocap = batch.mocap_frames > 0;
  const bool has_sensors = batch.sensor_samples > 0;
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement insert,
      conn.Prepare("INSERT INTO batches (robot_id, session_id, seq, content_hash, "
                   "content_sha256, mocap_frames, sensor_samples, mocap_first_s, mocap_last_s, "
                   "sensor_first_s, sensor_last_s, summary, payload) "
                   "VALUES (?1, ?2, ?3, 0, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)"));
  insert.BindText(1, robot_id)
      .BindText(2, session_id)
      .Bind(3, batch.seq)
      .BindBlob(4, batch.content_hash)
      .Bind(5, batch.mocap_frames)
      .Bind(6, batch.sensor_samples)
      .Bind(7, has_mocap ? batch.mocap_first_s : 0.0)
      .Bind(8, has_mocap ? batch.mocap_last_s : 0.0)
      .Bind(9, has_sensors ? batch.sensor_first_s : 0.0)
      .Bind(10, has_sensors ? batch.sensor_last_s : 0.0)
      .BindBlob(11, batch.summary)
      .BindBlob(12, batch.payload);
  CALIB_STORAGE_RETURN_IF_ERROR(insert.Run());

  // Same transaction as the insert, so the counters can never disagree with
  // the stored batches, even after a crash.
  counters.next_seq = batch.seq + 1;
  counters.mocap_frames += batch.mocap_frames;
  counters.sensor_samples += batch.sensor_samples;
  counters.stored_bytes += static_cast<int64_t>(batch.payload.size() + batch.summary.size());
  if (has_mocap) counters.last_mocap_s = batch.mocap_last_s;
  if (has_sensors) counters.last_sensor_s = batch.sensor_last_s;
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement update,
      conn.Prepare("UPDATE session_counters SET next_seq = ?3, mocap_frames = ?4, "
                   "sensor_samples = ?5, stored_bytes = ?6, last_mocap_s = ?7, "
                   "last_sensor_s = ?8 WHERE robot_id = ?1 AND session_id = ?2"));
  update.BindText(1, robot_id)
      .BindText(2, session_id)
      .Bind(3, counters.next_seq)
      .Bind(4, counters.mocap_frames)
      .Bind(5, counters.sensor_samples)
      .Bind(6, counters.stored_bytes);
  if (counters.last_mocap_s.has_value()) {
    update.Bind(7, *counters.last_mocap_s);
  } else {
    update.BindNull(7);
  }
  if (counters.last_sensor_s.has_value()) {
    update.Bind(8, *counters.last_sensor_s);
  } else {
    update.BindNull(8);
  }
  CALIB_STORAGE_RETURN_IF_ERROR(update.Run());
  CALIB_CHECK(conn.changes() == 1);
  return AppendResult{.duplicate = false,
                      .seq = batch.seq,
                      .mocap_frames = counters.mocap_frames,
                      .sensor_samples = counters.sensor_samples};
}

absl::StatusOr<UploadStatusRow> GetUploadStatus(Connection& conn, const std::string& robot_id,
                                                const std::string& session_id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(Counters counters, ReadCounters(conn, robot_id, session_id));
  return UploadStatusRow{.next_seq = counters.next_seq,
                         .batches = counters.next_seq,
                         .mocap_frames = counters.mocap_frames,
                         .sensor_samples = counters.sensor_samples,
                         .stored_bytes = counters.stored_bytes,
                         .last_mocap_s = counters.last_mocap_s.value_or(0),
                         .last_sensor_s = counters.last_sensor_s.value_or(0),
                         .state = counters.state};
}

absl::Status ReadBatches(Connection& conn, const std::string& robot_id,
                         const std::string& session_id, int64_t start_seq,
                         const std::function<bool(BatchRow&)>& visit) {
  // Distinguish "no such session" from "no batches yet".
  CALIB_STORAGE_RETURN_IF_ERROR(ReadCounters(conn, robot_id, session_id).status());
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt,
      conn.Prepare("SELECT seq, content_hash, mocap_frames, sensor_samples, mocap_first_s, "
                   "mocap_last_s, sensor_first_s, sensor_last_s, summary, payload, "
                   "content_sha256 FROM batches "
                   "WHERE robot_id = ?1 AND session_id = ?2 AND seq >= ?3 ORDER BY seq"));
  stmt.BindText(1, robot_id).BindText(2, session_id).Bind(3, start_seq);
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return absl::OkStatus();
    BatchRow row{.robot_id = robot_id,
                 .session_id = session_id,
                 .seq = stmt.ColumnInt64(0),
                 .payload = stmt.ColumnString(9),
                 .summary = stmt.ColumnString(8),
                 .content_hash = stmt.ColumnIsNull(10)
                                     ? LegacyHashBytes(static_cast<uint64_t>(stmt.ColumnInt64(1)))
                                     : stmt.ColumnString(10),
                 .mocap_frames = stmt.ColumnInt64(2),
                 .sensor_samples = stmt.ColumnInt64(3),
                 .mocap_first_s = stmt.ColumnDouble(4),
                 .mocap_last_s = stmt.ColumnDouble(5),
                 .sensor_first_s = stmt.ColumnDouble(6),
                 .sensor_last_s = stmt.ColumnDouble(7)};
    if (!visit(row)) return absl::OkStatus();
  }
}

absl::StatusOr<std::vector<std::string>> BatchSummaries(Connection& conn,
                                                        const std::string& robot_id,
                                                        const std::string& session_id) {
  CALIB_STORAGE_RETURN_IF_ERROR(ReadCounters(conn, robot_id, session_id).status());
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement stmt, conn.Prepare("SELECT summary FROM batches "
                                   "WHERE robot_id = ?1 AND session_id = ?2 ORDER BY seq"));
  stmt.BindText(1, robot_id).BindText(2, session_id);
  std::vector<std::string> summaries;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return summaries;
    summaries.push_back(stmt.ColumnString(0));
  }
}

}  // namespace calib::storage::internal
