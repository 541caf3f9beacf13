// UploadWorkers: the threads that do an upload's CPU work (decoding,
// checking, hashing and summarising each batch) off gRPC's callback threads.
//
// gRPC runs every callback reaction of the server, health checks included,
// on a few shared threads. A reaction that parses and checks a 0.5 MB batch
// holds one of them for milliseconds, and a hundred streams doing so queue
// every other call's reactions behind theirs (health checks took up to 2 s).
// Upload reactions therefore only hand the received bytes here and return.
//
// The queue is bounded by its callers: each upload stream has at most one
// task queued or running (it reads its next message only after), so it holds
// at most one task per open stream. Tasks run in FIFO order.
//
// Example:
//   UploadWorkers workers(2);
//   workers.Run([this] { DecodeAndQueue(); });  // on a worker thread, soon
#ifndef CALIB_SERVER_UPLOAD_WORKERS_H_
#define CALIB_SERVER_UPLOAD_WORKERS_H_

#include <deque>
#include <functional>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace calib::server {

class UploadWorkers {
 public:
  // Starts `threads` (>= 1) threads, each first running `on_thread_start`
  // if set (calibd lowers their priority there: thread_priority.h).
  explicit UploadWorkers(int threads, std::function<void()> on_thread_start = {});
  // Runs every task queued so far, then joins the threads.
  ~UploadWorkers();

  UploadWorkers(const UploadWorkers&) = delete;
  UploadWorkers& operator=(const UploadWorkers&) = delete;

  // Queues `task` to run once on a worker thread. Not callable from the
  // destructor's drain onwards, except from a task.
  void Run(std::function<void()> task);

 private:
  void Loop();

  absl::Mutex mu_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> threads_;  // last: start after the rest is built
};

}  // namespace calib::server

#endif  // CALIB_SERVER_UPLOAD_WORKERS_H_
