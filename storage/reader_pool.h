// A fixed pool of read-only connections. In WAL mode each sees a consistent
// snapshot and never waits behind the writer.
#ifndef CALIB_STORAGE_READER_POOL_H_
#define CALIB_STORAGE_READER_POOL_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "storage/sqlite.h"

namespace calib::storage::internal {

class ReaderPool {
 public:
  // Opens `count` read-only connections to `path`, which must already exist
  // in WAL mode (the writer connection creates it).
  static absl::StatusOr<std::unique_ptr<ReaderPool>> Open(const std::string& path, int count,
                                                          int busy_timeout_ms);

  // Exclusive use of one connection; returned to the pool on destruction.
  class Lease {
   public:
    Lease(Lease&& other) noexcept
        : pool_(std::exchange(other.pool_, nullptr)), conn_(other.conn_) {}
    Lease& operator=(Lease&&) = delete;
    ~Lease() {
      if (pool_ != nullptr) pool_->Return(conn_);
    }
    Connection& operator*() const { return *conn_; }
    Connection* operator->() const { return conn_; }

   private:
    friend class ReaderPool;
    Lease(ReaderPool* pool, Connection* conn) : pool_(pool), conn_(conn) {}
    ReaderPool* pool_;
    Connection* conn_;
  };

  // Waits for a free connection.
  Lease Acquire();

  // Runs `fn` on a leased connection inside one read transaction, so all of
  // its queries see the same snapshot.
  absl::Status InSnapshot(const std::function<absl::Status(Connection&)>& fn);

 private:
  ReaderPool() = default;
  void Return(Connection* conn);

  std::vector<std::unique_ptr<Connection>> connections_;  // fixed after Open
  absl::Mutex mu_;
  std::vector<Connection*> idle_ ABSL_GUARDED_BY(mu_);
};

}  // namespace calib::storage::internal

#endif  // CALIB_STORAGE_READER_POOL_H_
