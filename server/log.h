// Minimal structured logging to stderr: abseil 20220623 has no absl/log.
//
//   CALIB_LOG("listening on %s", address);
#ifndef CALIB_SERVER_LOG_H_
#define CALIB_SERVER_LOG_H_

#include <cstdio>
#include <string>

#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace calib::server::internal {

template <typename... Args>
void Log(const absl::FormatSpec<Args...>& format, const Args&... args) {
  std::string line = absl::StrCat(
      absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(), absl::UTCTimeZone()), " calibd: ",
      absl::StrFormat(format, args...), "\n");
  std::fputs(line.c_str(), stderr);
}

}  // namespace calib::server::internal

#define CALIB_LOG(...) ::calib::server::internal::Log(__VA_ARGS__)

#endif  // CALIB_SERVER_LOG_H_
