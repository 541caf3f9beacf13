// API tokens. Only the hash of a token's secret is stored.
#include "absl/strings/str_cat.h"
#include "storage/ops.h"

namespace calib::storage::internal {
namespace {

constexpr absl::string_view kTokenColumns = "id, hash, role, robot_id, label, create_time_us";

TokenRow ReadToken(const Statement& stmt) {
  return TokenRow{.id = stmt.ColumnString(0),
                  .hash = stmt.ColumnString(1),
                  .role = static_cast<Role>(stmt.ColumnInt64(2)),
                  .robot_id = stmt.ColumnString(3),
                  .label = stmt.ColumnString(4),
                  .create_time_us = stmt.ColumnInt64(5)};
}

// Whether `sql` (one text parameter) yields a row for `value`.
absl::StatusOr<bool> Exists(Connection& conn, absl::string_view sql, const std::string& value) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, value);
  return stmt.Step();
}

}  // namespace

absl::Status InsertToken(Connection& conn, const TokenRow& row) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool id_taken,
                                 Exists(conn, "SELECT 1 FROM tokens WHERE id = ?1", row.id));
  if (id_taken) return absl::AlreadyExistsError(absl::StrCat(TokenName(row.id), " already exists"));
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool hash_taken,
                                 Exists(conn, "SELECT 1 FROM tokens WHERE hash = ?1", row.hash));
  if (hash_taken) {
    return absl::AlreadyExistsError(
        absl::StrCat("another token already has the hash of ", TokenName(row.id)));
  }
  CALIB_STORAGE_ASSIGN_OR_RETURN(
      Statement insert,
      conn.Prepare("INSERT INTO tokens (id, hash, role, robot_id, label, create_time_us) "
                   "VALUES (?1, ?2, ?3, ?4, ?5, ?6)"));
  insert.BindText(1, row.id)
      .BindText(2, row.hash)
      .Bind(3, int64_t{static_cast<int>(row.role)})
      .BindText(4, row.robot_id)
      .BindText(5, row.label)
      .Bind(6, row.create_time_us != 0 ? row.create_time_us : NowMicros());
  return insert.Run();
}

absl::Status DeleteToken(Connection& conn, const std::string& id) {
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement del, conn.Prepare("DELETE FROM tokens WHERE id = ?1"));
  del.BindText(1, id);
  CALIB_STORAGE_RETURN_IF_ERROR(del.Run());
  if (conn.changes() == 0) return absl::NotFoundError(absl::StrCat(TokenName(id), " not found"));
  return absl::OkStatus();
}

absl::StatusOr<std::optional<TokenRow>> FindTokenByHash(Connection& conn, const std::string& hash) {
  static const std::string sql =
      absl::StrCat("SELECT ", kTokenColumns, " FROM tokens WHERE hash = ?1");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  stmt.BindText(1, hash);
  CALIB_STORAGE_ASSIGN_OR_RETURN(bool found, stmt.Step());
  if (!found) return std::nullopt;
  return ReadToken(stmt);
}

absl::StatusOr<std::vector<TokenRow>> ListTokens(Connection& conn) {
  static const std::string sql = absl::StrCat("SELECT ", kTokenColumns, " FROM tokens ORDER BY id");
  CALIB_STORAGE_ASSIGN_OR_RETURN(Statement stmt, conn.Prepare(sql));
  std::vector<TokenRow> rows;
  while (true) {
    CALIB_STORAGE_ASSIGN_OR_RETURN(bool has_row, stmt.Step());
    if (!has_row) return rows;
    rows.push_back(ReadToken(stmt));
  }
}

}  // namespace calib::storage::internal
