#include "client/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <ostream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/cli_common.h"

namespace calib::calibctl {
namespace {

struct Rates {
  double fraction;  // Of this upload's batches, 0..1.
  double bytes_per_s;
  std::string eta;  // "0:07", or "?" before the first ack.
};

Rates ComputeRates(const client::UploadProgress& p) {
  const int64_t todo = std::max<int64_t>(1, p.total_batches - p.first_seq);
  const int64_t done = std::clamp<int64_t>(p.next_seq - p.first_seq, 0, todo);
  const double seconds = absl::ToDoubleSeconds(p.elapsed);
  Rates rates{static_cast<double>(done) / todo, seconds > 0 ? p.acked_bytes / seconds : 0, "?"};
  if (done > 0 && seconds > 0) {
    rates.eta = FormatClock(absl::Seconds(seconds * (todo - done) / done));
  }
  return rates;
}

}  // namespace

std::string FormatProgressBar(const client::UploadProgress& progress, int width) {
  const Rates rates = ComputeRates(progress);
  std::string tail =
      absl::StrFormat(" %3d%%  %d/%d batches  %s/s  ETA %s", static_cast<int>(rates.fraction * 100),
                      progress.next_seq, progress.total_batches,
                      FormatBytes(static_cast<int64_t>(rates.bytes_per_s)), rates.eta);
  // The bar takes what the text leaves, between 10 and 40 columns.
  const int bar = std::clamp(width - static_cast<int>(tail.size()) - 3, 10, 40);
  const int filled = static_cast<int>(rates.fraction * bar);
  return absl::StrCat("[", std::string(filled, '#'), std::string(bar - filled, '.'), "]", tail);
}

std::string FormatProgressLine(const client::UploadProgress& progress) {
  const Rates rates = ComputeRates(progress);
  return absl::StrFormat("upload: %d%% (%d/%d batches), %s in %s, %s/s, ETA %s",
                         static_cast<int>(rates.fraction * 100), progress.next_seq,
                         progress.total_batches, FormatBytes(progress.acked_bytes),
                         FormatClock(progress.elapsed),
                         FormatBytes(static_cast<int64_t>(rates.bytes_per_s)), rates.eta);
}

ProgressDisplay::ProgressDisplay(std::ostream& out, bool terminal)
    : out_(out), terminal_(terminal), width_(terminal ? TerminalWidth() : 80) {}

void ProgressDisplay::Update(const client::UploadProgress& progress) {
  const bool last = progress.next_seq >= progress.total_batches;
  if (terminal_) {
    // Redraw in place; throttled so that small batches do not flood the tty.
    const absl::Time now = absl::Now();
    if (!last && now - last_draw_ < absl::Milliseconds(100)) return;
    last_draw_ = now;
    out_ << "\r" << FormatProgressBar(progress, width_ - 1) << "\x1b[K" << std::flush;
    drawn_ = true;
    return;
  }
  // Plain output: one line per completed quarter (the last one at 100%).
  const int64_t todo = std::max<int64_t>(1, progress.total_batches - progress.first_seq);
  const int quarters = static_cast<int>(4 * (progress.next_seq - progress.first_seq) / todo);
  if (quarters > quarters_printed_) {
    quarters_printed_ = quarters;
    out_ << FormatProgressLine(progress) << "\n" << std::flush;
  }
}

void ProgressDisplay::Finish() {
  if (drawn_) out_ << "\n" << std::flush;
  drawn_ = false;
}

int TerminalWidth() {
  winsize size{};
  if (ioctl(STDOUT_FILENO, TIOCGWINSZ, &size) == 0 && size.ws_col > 20) return size.ws_col;
  return 80;
}

}  // namespace calib::calibctl
