#include "storage/reader_pool.h"

#include "calib/check.h"

namespace calib::storage::internal {

absl::StatusOr<std::unique_ptr<ReaderPool>> ReaderPool::Open(const std::string& path, int count,
                                                             int busy_timeout_ms) {
  std::unique_ptr<ReaderPool> pool(new ReaderPool());
  for (int i = 0; i < count; ++i) {
    absl::StatusOr<std::unique_ptr<Connection>> conn =
        Connection::Open(path, Connection::Mode::kReadOnly, busy_timeout_ms);
    if (!conn.ok()) return conn.status();
    pool->connections_.push_back(*std::move(conn));
  }
  absl::MutexLock lock(&pool->mu_);
  for (auto& conn : pool->connections_) pool->idle_.push_back(conn.get());
  return pool;
}

ReaderPool::Lease ReaderPool::Acquire() {
  absl::MutexLock lock(&mu_);
  auto available = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !idle_.empty(); };
  mu_.Await(absl::Condition(&available));
  Connection* conn = idle_.back();
  idle_.pop_back();
  return Lease(this, conn);
}

void ReaderPool::Return(Connection* conn) {
  absl::MutexLock lock(&mu_);
  idle_.push_back(conn);
}

absl::Status ReaderPool::InSnapshot(const std::function<absl::Status(Connection&)>& fn) {
  Lease conn = Acquire();
  // A deferred BEGIN takes the snapshot at the first read, and holds it to
  // COMMIT.
  if (absl::Status s = conn->Run("BEGIN"); !s.ok()) return s;
  absl::Status status = fn(*conn);
  // Ending a read transaction only releases the snapshot; it cannot lose
  // data, and ROLLBACK of a read transaction always succeeds.
  absl::Status end = conn->in_transaction() ? conn->Run("COMMIT") : absl::OkStatus();
  if (conn->in_transaction()) (void)conn->Run("ROLLBACK");
  CALIB_CHECK(!conn->in_transaction());
  if (status.ok()) status = end;
  return status;
}

}  // namespace calib::storage::internal
