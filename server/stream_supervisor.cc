#include "server/stream_supervisor.h"

#include "absl/strings/str_format.h"

namespace calib::server {

absl::Status StreamLimits::Validate() const {
  if (max_streams_per_principal < 1) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "max_streams_per_principal is %d; must be >= 1", max_streams_per_principal));
  }
  if (max_streams_total < max_streams_per_principal) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_streams_total is %d; must be >= max_streams_per_principal (%d)",
                        max_streams_total, max_streams_per_principal));
  }
  if (idle_timeout <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "idle_timeout is %s; must be > 0", absl::FormatDuration(idle_timeout)));
  }
  if (tick <= absl::ZeroDuration() || tick > idle_timeout) {
    return absl::InvalidArgumentError(
        absl::StrFormat("tick is %s; must be > 0 and <= idle_timeout (%s)",
                        absl::FormatDuration(tick), absl::FormatDuration(idle_timeout)));
  }
  return absl::OkStatus();
}

StreamSupervisor::StreamSupervisor(StreamLimits limits,
                                   std::function<void(bool can_take_work)> on_capacity)
    : limits_(limits), on_capacity_(std::move(on_capacity)), thread_([this] { Run(); }) {}

StreamSupervisor::~StreamSupervisor() {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (thread_.joinable()) thread_.join();
}

absl::Status StreamSupervisor::Admit(const std::string& principal, SupervisedStream* stream) {
  bool now_full = false;
  {
    absl::MutexLock lock(&mu_);
    const int total = static_cast<int>(streams_.size());
    if (total >= limits_.max_streams_total) {
      return absl::ResourceExhaustedError(absl::StrFormat(
          "calibd holds %d open streams, its limit (--max-streams); retry later", total));
    }
    int& mine = per_principal_[principal];
    if (mine >= limits_.max_streams_per_principal) {
      return absl::ResourceExhaustedError(absl::StrFormat(
          "this token already holds %d open streams, its limit (--max-streams-per-token); "
          "close one or retry later",
          mine));
    }
    ++mine;
    streams_.emplace(stream, principal);
    now_full = total + 1 == limits_.max_streams_total;
  }
  if (now_full && on_capacity_) on_capacity_(false);
  return absl::OkStatus();
}

void StreamSupervisor::Release(SupervisedStream* stream) {
  bool was_full = false;
  {
    // Taking the lock waits out a tick in progress, so no OnTick runs on the
    // stream after this.
    absl::MutexLock lock(&mu_);
    auto it = streams_.find(stream);
    if (it == streams_.end()) return;
    was_full = static_cast<int>(streams_.size()) == limits_.max_streams_total;
    auto count = per_principal_.find(it->second);
    if (--count->second == 0) per_principal_.erase(count);
    streams_.erase(it);
  }
  if (was_full && on_capacity_) on_capacity_(true);
}

void StreamSupervisor::Wake() {
  absl::MutexLock lock(&mu_);
  woken_ = true;
}

int StreamSupervisor::open_streams() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(streams_.size());
}

void StreamSupervisor::Run() {
  absl::MutexLock lock(&mu_);
  while (true) {
    auto wake = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return woken_ || stopping_; };
    mu_.AwaitWithTimeout(absl::Condition(&wake), limits_.tick);
    if (stopping_) return;
    woken_ = false;
    const absl::Time now = absl::Now();
    for (auto& [stream, principal] : streams_) stream->OnTick(now);
  }
}

}  // namespace calib::server
