// The single writer thread: owns the only read-write connection and runs
// queued closures in coalesced transactions.
//
// The thread pops everything queued (bounded by the coalescing limits), runs
// BEGIN IMMEDIATE, each closure inside its own SAVEPOINT (rolled back alone
// if the closure fails), COMMIT, and only then completes the closures, so a
// resolved future means the write is durable.
#ifndef CALIB_STORAGE_WRITER_H_
#define CALIB_STORAGE_WRITER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <thread>
#include <type_traits>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "storage/sqlite.h"

namespace calib::storage::internal {

// One queued mutation.
class WriteOp {
 public:
  explicit WriteOp(int64_t bytes) : bytes_(bytes) {}
  virtual ~WriteOp() = default;

  // Runs on the writer thread inside the op's savepoint; a non-OK result
  // rolls the op back (it stores nothing).
  virtual absl::Status Apply(Connection& conn) = 0;
  // Called once, after the transaction: `txn` is OK when it committed, else
  // why it did not (begin/commit failure). Apply may not have run.
  virtual void Finish(const absl::Status& txn) = 0;

  int64_t bytes() const { return bytes_; }

 private:
  int64_t bytes_;
};

class Writer {
 public:
  struct Limits {
    int max_ops = 64;                       // closures per transaction (>= 1)
    int64_t max_bytes = int64_t{64} << 20;  // stop coalescing at this many bytes
  };
  struct Stats {
    int64_t transactions = 0;  // transactions attempted
    int64_t ops = 0;           // closures finished
  };

  // Starts the thread, which owns `conn` from now on and first runs
  // `on_thread_start` if set (calibd lowers the thread's priority there).
  Writer(std::unique_ptr<Connection> conn, Limits limits,
         std::function<void()> on_thread_start = {});
  // Drains the queue (every queued op is finished), then joins the thread.
  // Idempotent; later Enqueue()s fail at once. The connection stays open
  // until destruction.
  void Shutdown();
  // Shutdown(), then closes the connection.
  ~Writer();

  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Queues `op`. After shutdown began, finishes it at once with UNAVAILABLE.
  void Enqueue(std::unique_ptr<WriteOp> op);

  // Queues `fn(Connection&)`, which returns absl::Status or absl::StatusOr<T>,
  // and returns a future for its result: fn's own error if it failed, else the
  // transaction's error if the commit failed, else fn's value.
  template <typename F, typename R = std::invoke_result_t<F&, Connection&>>
  std::future<R> Submit(int64_t bytes, F fn);

  // As Submit, but hands the same result to `done` instead of a future.
  // `done` runs once, on the writer thread after the transaction (or at once
  // on the caller's thread when shutdown has begun): it must not block, and
  // must not call back into the writer synchronously.
  template <typename F, typename R = std::invoke_result_t<F&, Connection&>>
  void SubmitThen(int64_t bytes, F fn, std::function<void(R)> done);

  // Blocks until every op queued before the call is finished. Not callable
  // from an op.
  void Flush();

  Stats stats() const;

 private:
  template <typename F, typename R>
  class FnOp;

  void Run();
  // Runs `ops` in one transaction and finishes them.
  void RunTransaction(std::deque<std::unique_ptr<WriteOp>>& ops);
  // Runs a cached control statement (BEGIN, COMMIT, SAVEPOINT...), retrying
  // briefly on SQLITE_BUSY that the busy handler did not absorb.
  absl::Status Control(const char* sql);

  const Limits limits_;
  std::unique_ptr<Connection> conn_;  // writer thread only

  mutable absl::Mutex mu_;
  std::deque<std::unique_ptr<WriteOp>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  int64_t enqueued_ ABSL_GUARDED_BY(mu_) = 0;  // ops ever queued
  int64_t finished_ ABSL_GUARDED_BY(mu_) = 0;  // ops ever finished
  int64_t transactions_ ABSL_GUARDED_BY(mu_) = 0;

  std::thread thread_;  // last: starts after everything above is built
};

// --- Implementation details -------------------------------------------------

template <typename F, typename R>
class Writer::FnOp final : public WriteOp {
 public:
  FnOp(int64_t bytes, F fn, std::function<void(R)> done)
      : WriteOp(bytes), fn_(std::move(fn)), done_(std::move(done)) {}

  absl::Status Apply(Connection& conn) override {
    result_ = fn_(conn);
    applied_ = true;
    if constexpr (std::is_same_v<R, absl::Status>) {
      return result_;
    } else {
      return result_.status();
    }
  }

  void Finish(const absl::Status& txn) override {
    // A closure that failed keeps its own (more precise) error; one that
    // succeeded reports the transaction's failure, since nothing was stored.
    if (!applied_ || (result_.ok() && !txn.ok())) {
      done_(R(txn.ok() ? absl::InternalError("write op finished without running") : txn));
    } else {
      done_(std::move(result_));
    }
  }

 private:
  F fn_;
  std::function<void(R)> done_;
  R result_ = R(absl::UnknownError("not run"));
  bool applied_ = false;
};

template <typename F, typename R>
std::future<R> Writer::Submit(int64_t bytes, F fn) {
  auto promise = std::make_shared<std::promise<R>>();
  std::future<R> future = promise->get_future();
  SubmitThen<F, R>(bytes, std::move(fn),
                   [promise](R result) { promise->set_value(std::move(result)); });
  return future;
}

template <typename F, typename R>
void Writer::SubmitThen(int64_t bytes, F fn, std::function<void(R)> done) {
  static_assert(std::is_same_v<R, absl::Status> || std::is_constructible_v<R, absl::Status>,
                "fn must return absl::Status or absl::StatusOr<T>");
  Enqueue(std::make_unique<FnOp<F, R>>(bytes, std::move(fn), std::move(done)));
}

}  // namespace calib::storage::internal

#endif  // CALIB_STORAGE_WRITER_H_
