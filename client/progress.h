// Upload progress for calibctl: a redrawn bar on a terminal, occasional
// plain lines otherwise (logs, pipes, CI).
//
// Example:
//   ProgressDisplay display(std::cout, isatty(STDOUT_FILENO));
//   options.on_progress = [&](const client::UploadProgress& p) { display.Update(p); };
//   ... upload ...
//   display.Finish();
#ifndef CALIB_CLIENT_PROGRESS_H_
#define CALIB_CLIENT_PROGRESS_H_

#include <iosfwd>

#include "absl/time/time.h"
#include "client/uploader.h"

namespace calib::calibctl {

// One line of at most `width` columns, e.g.
//   [##########..........]  50%  141/282 batches  12.3 MB/s  ETA 0:07
std::string FormatProgressBar(const client::UploadProgress& progress, int width);

// "upload: 50% (141/282 batches), 46.0 MB in 0:04, 12.3 MB/s, ETA 0:04"
std::string FormatProgressLine(const client::UploadProgress& progress);

class ProgressDisplay {
 public:
  // `terminal`: redraw one bar in place (at most 10 times a second);
  // otherwise print a line at each quarter of the upload.
  ProgressDisplay(std::ostream& out, bool terminal);

  void Update(const client::UploadProgress& progress);
  // Ends the bar's line; call once after the upload, also on failure.
  void Finish();

 private:
  std::ostream& out_;
  bool terminal_;
  int width_;
  bool drawn_ = false;
  absl::Time last_draw_ = absl::InfinitePast();
  int quarters_printed_ = 0;
};

// Columns of the terminal on stdout (80 when unknown).
int TerminalWidth();

}  // namespace calib::calibctl

#endif  // CALIB_CLIENT_PROGRESS_H_
