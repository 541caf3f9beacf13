#include "server/thread_priority.h"

#include <algorithm>
#include <cerrno>
#include <cstring>

#ifdef __linux__
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

#include "absl/strings/str_format.h"
#include "server/log.h"

namespace calib::server {

// Linux keeps a nice value per thread: PRIO_PROCESS with a thread id sets
// that thread's alone (setpriority(2), "BUGS"), unlike POSIX's per process.
absl::Status LowerCurrentThreadPriority(int increment) {
  if (increment < 0 || increment > 19) {
    return absl::InvalidArgumentError(
        absl::StrFormat("nice increment is %d; must be in 0..19", increment));
  }
  if (increment == 0) return absl::OkStatus();
#ifdef __linux__
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  errno = 0;
  const int current = ::getpriority(PRIO_PROCESS, tid);  // -1 is also a valid value
  if (current == -1 && errno != 0) {
    return absl::InternalError(absl::StrFormat("getpriority: %s", std::strerror(errno)));
  }
  const int target = std::min(current + increment, 19);
  if (::setpriority(PRIO_PROCESS, tid, target) != 0) {
    return absl::InternalError(
        absl::StrFormat("setpriority(%d): %s", target, std::strerror(errno)));
  }
#endif
  return absl::OkStatus();
}

std::function<void()> BackgroundThreadStart(int increment) {
  return [increment] {
    if (absl::Status s = LowerCurrentThreadPriority(increment); !s.ok()) {
      CALIB_LOG("background thread stays at normal priority: %s", s.ToString());
    }
  };
}

}  // namespace calib::server
