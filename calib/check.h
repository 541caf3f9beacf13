// CALIB_CHECK: the project's one check macro (engine, storage, server), for
// broken invariants only: a programming error, never anything data can cause
// (a session, a robot config, a model, a non-finite number out of a solve),
// which gets an absl::Status the caller can report. Debian's abseil has no
// absl/log, so this is the small always-on equivalent of CHECK: on failure it
// prints file, line, condition and the streamed message to stderr and aborts,
// in every build type (unlike assert, it never compiles out; do not use
// assert).
//
// Example:
//   CALIB_CHECK(n >= 2) << "Curve needs two points, got " << n;
#ifndef CALIB_CALIB_CHECK_H_
#define CALIB_CALIB_CHECK_H_

#include <cstdio>
#include <cstdlib>
#include <sstream>

namespace calib::internal {

class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition) {
    stream_ << file << ":" << line << ": CHECK failed: " << condition << " ";
  }
  CheckFailure(const CheckFailure&) = delete;
  CheckFailure& operator=(const CheckFailure&) = delete;
  [[noreturn]] ~CheckFailure() {
    std::fprintf(stderr, "%s\n", stream_.str().c_str());
    std::fflush(stderr);
    std::abort();
  }
  std::ostream& stream() { return stream_; }

 private:
  std::ostringstream stream_;
};

}  // namespace calib::internal

#define CALIB_CHECK(condition) \
  if (condition) {             \
  } else                       \
    ::calib::internal::CheckFailure(__FILE__, __LINE__, #condition).stream()

#endif  // CALIB_CALIB_CHECK_H_
