// StreamSupervisor: admission, per-principal limits and idle timeouts for
// calibd's streaming calls (UploadSamples, ReadSamples, WatchCalibration).
//
// The streaming calls run on gRPC's callback API, so an idle stream holds no
// thread; what it still holds is memory and a slot here. The supervisor
//  * admits a stream only while its principal (token) has fewer than
//    `max_streams_per_principal` open and the server fewer than
//    `max_streams_total` (RESOURCE_EXHAUSTED naming the limit and its flag);
//  * ticks every open stream from one thread every `tick`, so a stream can
//    end itself when it made no progress for `idle_timeout` and a watch can
//    poll its job;
//  * reports whether the server can take more streams (health).
//
// Threading: Admit/Release/Wake from any thread. OnTick runs on the
// supervisor thread with the registry locked; it must not call Admit or
// Release (gRPC never runs OnDone inline from a Finish or Start* call, so a
// reactor that finishes itself from OnTick releases later, from OnDone).
//
// Example:
//   StreamSupervisor supervisor(limits, [&](bool ok) { health->SetServingStatus(ok); });
//   if (absl::Status s = supervisor.Admit(who.token_id, this); !s.ok()) Finish(ToGrpcStatus(s));
//   ...
//   void OnDone() override { supervisor.Release(this); delete this; }
#ifndef CALIB_SERVER_STREAM_SUPERVISOR_H_
#define CALIB_SERVER_STREAM_SUPERVISOR_H_

#include <functional>
#include <string>
#include <thread>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace calib::server {

struct StreamLimits {
  // Open streams one token may hold (--max-streams-per-token). A robot needs
  // one upload plus a watch or two; 32 leaves room for a lab script's
  // parallel downloads.
  int max_streams_per_principal = 32;
  // Open streams in all (--max-streams). An open upload holds at most
  // `upload_window` batches in memory; ingest_bench reports calibd's peak RSS.
  int max_streams_total = 4096;
  // A stream that makes no progress (no message read or written, no commit)
  // for this long is ended with UNAVAILABLE (--stream-idle-timeout-s). A
  // robot uploading at any rate sends a batch every ~2 s; a watch waiting on a
  // queued job is not idle (it is waiting for the server, not the client).
  absl::Duration idle_timeout = absl::Seconds(60);
  // How often streams are ticked (watch polling and idle checks).
  absl::Duration tick = absl::Milliseconds(250);

  // Names the field, its value and the rule.
  absl::Status Validate() const;
};

// A reactor the supervisor ticks.
class SupervisedStream {
 public:
  virtual ~SupervisedStream() = default;
  // Called on the supervisor thread about every `tick` (and after Wake()),
  // with the time of the tick. See the threading note above.
  virtual void OnTick(absl::Time now) = 0;
};

class StreamSupervisor {
 public:
  // `on_capacity` is called (from the thread that changed it) with false
  // when the total limit is reached and true when a slot frees again.
  StreamSupervisor(StreamLimits limits, std::function<void(bool can_take_work)> on_capacity);
  // Stops the thread. Every admitted stream must have been released.
  ~StreamSupervisor();

  StreamSupervisor(const StreamSupervisor&) = delete;
  StreamSupervisor& operator=(const StreamSupervisor&) = delete;

  // Registers `stream` for `principal`, or RESOURCE_EXHAUSTED naming the
  // limit that is full.
  absl::Status Admit(const std::string& principal, SupervisedStream* stream);
  // Unregisters `stream`; once it returns, no OnTick runs on it.
  void Release(SupervisedStream* stream);
  // Ticks every stream soon (e.g. a calibration job changed state).
  void Wake();

  const StreamLimits& limits() const { return limits_; }
  int open_streams() const;

 private:
  void Run();

  const StreamLimits limits_;
  const std::function<void(bool)> on_capacity_;
  mutable absl::Mutex mu_;
  absl::flat_hash_map<SupervisedStream*, std::string> streams_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, int> per_principal_ ABSL_GUARDED_BY(mu_);
  bool woken_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;  // last: starts once the above exist
};

}  // namespace calib::server

#endif  // CALIB_SERVER_STREAM_SUPERVISOR_H_
