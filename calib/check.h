// CALIB_CHECK: the engine's channel for broken invariants (a programming
// error, never bad user input, which gets an absl::Status). Debian's abseil
// has no absl/log, so this is the small always-on equivalent of CHECK: on
// failure it prints file, line, condition and the streamed message to stderr
// and aborts, in every build type.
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
