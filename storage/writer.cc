#include "storage/writer.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "calib/check.h"

namespace calib::storage::internal {
namespace {

// Extra attempts for a control statement that still gets SQLITE_BUSY after
// the connection's busy handler gave up (or was bypassed by SQLite's deadlock
// avoidance), with a doubling pause between them.
constexpr int kBusyRetries = 4;
constexpr auto kFirstBusyPause = std::chrono::milliseconds(2);

}  // namespace

Writer::Writer(std::unique_ptr<Connection> conn, Limits limits,
               std::function<void()> on_thread_start)
    : limits_(limits), conn_(std::move(conn)) {
  CALIB_CHECK(conn_ != nullptr && limits_.max_ops >= 1 && limits_.max_bytes >= 1);
  thread_ = std::thread([this, start = std::move(on_thread_start)] {
    if (start) start();
    Run();
  });
}

Writer::~Writer() { Shutdown(); }

void Writer::Shutdown() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (thread_.joinable()) thread_.join();
  absl::MutexLock lock(&mu_);
  CALIB_CHECK(queue_.empty());
}

void Writer::Enqueue(std::unique_ptr<WriteOp> op) {
  {
    absl::MutexLock lock(&mu_);
    if (!stopping_) {
      queue_.push_back(std::move(op));
      ++enqueued_;
      return;
    }
  }
  op->Finish(absl::UnavailableError("database is shutting down; write not queued"));
}

void Writer::Flush() {
  CALIB_CHECK(std::this_thread::get_id() != thread_.get_id());
  absl::MutexLock lock(&mu_);
  const int64_t target = enqueued_;
  auto done = [this, target]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return finished_ >= target; };
  mu_.Await(absl::Condition(&done));
}

Writer::Stats Writer::stats() const {
  absl::MutexLock lock(&mu_);
  return Stats{.transactions = transactions_, .ops = finished_};
}

void Writer::Run() {
  std::deque<std::unique_ptr<WriteOp>> ops;
  while (true) {
    // Take everything queued, up to the limits; the op that crosses the byte
    // limit still joins (a single op larger than the limit must run too).
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this]()
                       ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !queue_.empty() || stopping_; };
      mu_.Await(absl::Condition(&ready));
      if (queue_.empty()) return;  // stopping, and drained
      int64_t bytes = 0;
      while (!queue_.empty() && static_cast<int>(ops.size()) < limits_.max_ops &&
             bytes < limits_.max_bytes) {
        bytes += queue_.front()->bytes();
        ops.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      ++transactions_;
    }
    RunTransaction(ops);
    // Futures are already resolved; count the ops afterwards so Flush()
    // returning implies their futures are ready.
    const int64_t count = static_cast<int64_t>(ops.size());
    ops.clear();
    absl::MutexLock lock(&mu_);
    finished_ += count;
  }
}

void Writer::RunTransaction(std::deque<std::unique_ptr<WriteOp>>& ops) {
  // A previous transaction whose ROLLBACK failed must not poison this one.
  if (conn_->in_transaction()) (void)Control("ROLLBACK");
  absl::Status txn = Control("BEGIN IMMEDIATE");
  if (txn.ok()) {
    for (std::unique_ptr<WriteOp>& op : ops) {
      txn = Control("SAVEPOINT op");
      if (!txn.ok()) break;
      absl::Status applied = op->Apply(*conn_);
      // On some errors (I/O, disk full, out of memory) SQLite rolls the whole
      // transaction back by itself: every op's work so far is gone.
      if (!conn_->in_transaction()) {
        txn = absl::Status(applied.ok() ? absl::StatusCode::kInternal : applied.code(),
                           absl::StrCat("write transaction rolled back by SQLite: ",
                                        applied.ok() ? "unknown cause" : applied.message()));
        break;
      }
      // A failed op is undone alone; the others in the transaction stay.
      if (!applied.ok()) {
        txn = Control("ROLLBACK TO op");
        if (!txn.ok()) break;
      }
      txn = Control("RELEASE op");
      if (!txn.ok()) break;
    }
    if (txn.ok()) txn = Control("COMMIT");
    if (!txn.ok() && conn_->in_transaction()) (void)Control("ROLLBACK");
  }
  for (std::unique_ptr<WriteOp>& op : ops) op->Finish(txn);
}

absl::Status Writer::Control(const char* sql) {
  auto pause = kFirstBusyPause;
  for (int attempt = 0;; ++attempt) {
    absl::Status status = conn_->Run(sql);
    if (status.ok() || attempt == kBusyRetries || !IsBusy(sqlite3_errcode(conn_->raw()))) {
      return status;
    }
    std::this_thread::sleep_for(pause);
    pause *= 2;
  }
}

}  // namespace calib::storage::internal
