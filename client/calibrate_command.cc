// calibctl calibrate: create a calibration job, watch it to the end (with a
// bar per stage on a terminal) and print its report.

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <iostream>
#include <optional>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "calib/pipeline/stage_proto.h"
#include "client/calibration_commands.h"
#include "client/progress.h"

namespace calib::calibctl {
namespace {

using calib::v1::Calibration;

// Re-watching after the stream broke with UNAVAILABLE (e.g. calibd
// restarting: the job is re-queued and runs again there). Consecutive
// failures only: any message received resets the count.
constexpr int kMaxRewatches = 8;
constexpr absl::Duration kFirstBackoff = absl::Milliseconds(500);
constexpr absl::Duration kMaxBackoff = absl::Seconds(4);
// How long each re-watch waits for the channel to come back before trying;
// without it a call fails at once while the channel is reconnecting.
constexpr absl::Duration kReconnectWait = absl::Seconds(5);

struct CalibrateFlags {
  std::string robot;
  std::vector<std::string> sessions;
  std::string id;
  std::vector<std::string> joints;
  std::optional<double> clock_offset_ms;
  bool skip_loop_closure = false;
  int max_iterations = 0;
  bool no_wait = false;
  std::string request_id;
};

bool IsTerminal(Calibration::State state) {
  return state == Calibration::SUCCEEDED || state == Calibration::FAILED ||
         state == Calibration::CANCELLED;
}

// "alignment     [########............]  42%  0:03"
std::string StageBar(const std::string& stage, double progress, absl::Duration elapsed, int width) {
  const double fraction = std::clamp(progress, 0.0, 1.0);
  const std::string head = absl::StrFormat("%-12s ", stage);
  const std::string tail =
      absl::StrFormat(" %3d%%  %s", static_cast<int>(fraction * 100), FormatClock(elapsed));
  const int bar = std::clamp(width - static_cast<int>(head.size() + tail.size()) - 2, 10, 40);
  const int filled = static_cast<int>(fraction * bar);
  return absl::StrCat(head, "[", std::string(filled, '#'), std::string(bar - filled, '.'), "]",
                      tail);
}

// Shows a job's progress as the watch reports it. On a terminal: one bar per
// stage, redrawn in place (and once a second, so the elapsed time moves
// while a stage reports nothing, e.g. when queued); a finished stage's bar
// stays as a line. Otherwise: one plain line per stage.
class StageDisplay {
 public:
  StageDisplay(std::ostream& out, bool terminal)
      : out_(out), terminal_(terminal), width_(terminal ? TerminalWidth() - 1 : 80) {
    if (terminal_) ticker_ = std::thread([this] { Tick(); });
  }
  ~StageDisplay() {
    {
      absl::MutexLock lock(&mu_);
      stopped_ = true;
    }
    if (ticker_.joinable()) ticker_.join();
  }
  StageDisplay(const StageDisplay&) = delete;
  StageDisplay& operator=(const StageDisplay&) = delete;

  void Update(const Calibration& c) {
    absl::MutexLock lock(&mu_);
    const absl::Time now = absl::Now();
    if (attempts_ > 0 && c.attempts() > attempts_) {
      EndLine();
      out_ << "attempt " << c.attempts() << ": the server started the job again\n";
      // The job runs its stages again: show the current one afresh.
      stage_.clear();
    }
    attempts_ = std::max(attempts_, c.attempts());
    const std::string stage(pipeline::StageProtoName(c.current_stage()));
    const bool new_stage = stage != stage_;
    if (IsTerminal(c.state())) {
      // The last stage's bar ends where the job did; no bar for "done".
      if (active_) {
        progress_ = c.progress();
        EndLine();
      }
      out_ << std::flush;
      return;
    }
    if (!terminal_) {
      if (new_stage) {
        out_ << absl::StrFormat("calibrate: %s (%d%% done, %s elapsed)\n", stage,
                                static_cast<int>(c.progress() * 100), FormatClock(now - start_))
             << std::flush;
      }
      stage_ = stage;
      return;
    }
    if (new_stage) {
      // The finished stage's bar ends where the next one starts and keeps
      // its own elapsed time.
      progress_ = c.progress();
      EndLine();
      stage_ = stage;
      stage_start_ = now;
    }
    progress_ = c.progress();
    active_ = true;
    Draw();
  }

  // Ends the bar's line so that other output (a warning on stderr) does not
  // run into it; the next Update draws the bar again.
  void Break() {
    absl::MutexLock lock(&mu_);
    EndLine();
  }

 private:
  void Draw() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    out_ << "\r" << StageBar(stage_, progress_, absl::Now() - stage_start_, width_) << "\x1b[K"
         << std::flush;
  }

  void EndLine() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!active_) return;
    Draw();
    out_ << "\n" << std::flush;
    active_ = false;
  }

  void Tick() {
    absl::MutexLock lock(&mu_);
    while (!stopped_) {
      mu_.AwaitWithTimeout(absl::Condition(&stopped_), absl::Seconds(1));
      if (!stopped_ && active_) Draw();
    }
  }

  absl::Mutex mu_;
  std::ostream& out_;
  const bool terminal_;
  const int width_;
  const absl::Time start_ = absl::Now();
  std::string stage_ ABSL_GUARDED_BY(mu_);
  double progress_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Time stage_start_ ABSL_GUARDED_BY(mu_) = absl::Now();
  int attempts_ ABSL_GUARDED_BY(mu_) = 0;
  // A bar is on the current line (and the ticker may redraw it).
  bool active_ ABSL_GUARDED_BY(mu_) = false;
  bool stopped_ ABSL_GUARDED_BY(mu_) = false;
  std::thread ticker_;
};

// Watches `name` until it is SUCCEEDED, FAILED or CANCELLED and returns that
// last state. The watch has no deadline (a job takes minutes); a stream
// broken with UNAVAILABLE is opened again after a backoff.
absl::StatusOr<Calibration> WatchToEnd(client::Connection& connection, const Calibration& created,
                                       StageDisplay* display) {
  Calibration last = created;
  int failures = 0;
  absl::Duration backoff = kFirstBackoff;
  while (true) {
    grpc::ClientContext context;
    calib::v1::WatchCalibrationRequest request;
    request.set_name(created.name());
    std::unique_ptr<grpc::ClientReader<Calibration>> reader =
        connection.calib().WatchCalibration(&context, request);
    Calibration message;
    while (reader->Read(&message)) {
      failures = 0;
      backoff = kFirstBackoff;
      last = message;
      if (display != nullptr) display->Update(last);
    }
    absl::Status status = client::ToAbslStatus(reader->Finish());
    if (IsTerminal(last.state())) return last;
    // The server ends a watch only after the final state; an early end is
    // treated as a broken stream.
    if (status.ok()) status = absl::UnavailableError("the watch ended before the job did");
    if (status.code() != absl::StatusCode::kUnavailable || ++failures > kMaxRewatches) {
      if (display != nullptr) display->Break();
      return absl::Status(
          status.code(),
          absl::StrCat(status.message(), " (watching ", created.name(),
                       "; the job goes on: see `calibctl calibration show ", created.name(), "`)"));
    }
    if (display != nullptr) display->Break();
    std::cerr << absl::StrFormat(
        "calibctl: watch interrupted (UNAVAILABLE: %s); watching again in %s (%d/%d)\n",
        status.message(), absl::FormatDuration(backoff), failures, kMaxRewatches);
    absl::SleepFor(backoff);
    backoff = std::min(backoff * 2, kMaxBackoff);
    connection.channel()->WaitForConnected(absl::ToChronoTime(absl::Now() + kReconnectWait));
  }
}

absl::Status RunCalibrate(CommandContext& ctx, const CalibrateFlags& flags) {
  absl::StatusOr<std::string> parent = client::RobotName(flags.robot);
  if (!parent.ok()) return parent.status();
  calib::v1::CreateCalibrationRequest request;
  request.set_parent(*parent);
  request.set_calibration_id(flags.id);
  request.set_request_id(flags.request_id);
  Calibration* calibration = request.mutable_calibration();
  for (const std::string& arg : flags.sessions) {
    absl::StatusOr<std::string> session = SessionOfRobot(*parent, arg);
    if (!session.ok()) return session.status();
    calibration->add_sessions(*session);
  }
  calib::v1::CalibrationOptions* options = calibration->mutable_options();
  for (const std::string& joint : flags.joints) options->add_joints(joint);
  if (flags.clock_offset_ms) options->set_clock_offset_s(*flags.clock_offset_ms / 1e3);
  options->set_skip_loop_closure(flags.skip_loop_closure);
  options->set_max_iterations(flags.max_iterations);

  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  Calibration created;
  {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().CreateCalibration(&context, request, &created));
    if (!status.ok()) return status;
  }
  const bool human = !ctx.flags.json;
  if (flags.no_wait) {
    if (human) {
      std::cout << "created " << created.name() << " (" << StateName(created.state()) << ")\n";
    } else {
      PrintJson(created);
    }
    return absl::OkStatus();
  }

  const absl::Time start = absl::Now();
  absl::StatusOr<Calibration> last;
  if (human) {
    std::cout << "created " << created.name() << "; watching it (Ctrl-C stops watching, not the "
              << "job)\n"
              << std::flush;
    StageDisplay display(std::cout, isatty(STDOUT_FILENO) != 0);
    display.Update(created);
    last = WatchToEnd(**connection, created, &display);
  } else {
    // stdout carries only the final JSON document.
    last = WatchToEnd(**connection, created, nullptr);
  }
  if (!last.ok()) return last.status();

  if (human) {
    const std::string took = FormatClock(absl::Now() - start);
    if (last->state() == Calibration::SUCCEEDED) {
      std::cout << last->name() << " succeeded in " << took << "\n\n";
    } else {
      // The error itself goes to stderr, as for any failed command.
      std::cout << last->name() << " " << StateName(last->state()) << " at stage "
                << pipeline::StageProtoName(last->current_stage()) << " after " << took
                << " (attempt " << last->attempts() << ")\n";
    }
  }
  if (human && last->state() != Calibration::SUCCEEDED) return TerminalStatus(*last);
  if (absl::Status printed = PrintCalibrationReport(ctx, **connection, *last); !printed.ok()) {
    return printed;
  }
  return TerminalStatus(*last);
}

}  // namespace

void AddCalibrateCommand(CLI::App& app, CommandContext& ctx) {
  auto flags = std::make_shared<CalibrateFlags>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate",
      "Calibrate a robot's joint sensors from its sealed sessions: create the job, follow it "
      "stage by stage, print the per-joint result (see `calibration show`).");
  cmd->add_option("ROBOT", flags->robot, "hand-1 or robots/hand-1")->required();
  cmd->add_option("--session", flags->sessions,
                  "a session to use (repeat the flag): s1, hand-1/s1 or "
                  "robots/hand-1/sessions/s1; at least one tracking session, any loop-closure "
                  "sessions")
      ->required()
      // One value per flag, so `--session s1 hand-1` cannot swallow the robot.
      ->allow_extra_args(false);
  cmd->add_option("--id", flags->id,
                  "calibration id, [a-z0-9-], starting with a letter; default: server-generated");
  cmd->add_option("--joints", flags->joints,
                  "joints to calibrate (default: every joint with a sensor); the others keep "
                  "their manual calibration")
      ->delimiter(',');
  AddClockOffsetOption(cmd, &flags->clock_offset_ms,
                       "known sensor - mocap clock offset; default: estimated");
  cmd->add_flag("--skip-loop-closure", flags->skip_loop_closure,
                "skip the loop-closure step even with loop-closure sessions");
  cmd->add_option("--max-iterations", flags->max_iterations,
                  "iteration cap of the joint solve (default 30)")
      ->check(CLI::Range(1, 10000));
  cmd->add_flag("--no-wait", flags->no_wait,
                "only create the job and print its name; follow it with `calibration show`");
  cmd->add_option("--request-id", flags->request_id,
                  "idempotency key: a retry with the same --id and request id returns the "
                  "first job instead of failing with ALREADY_EXISTS");
  SetExample(cmd,
             "  calibctl calibrate hand-1 --session s1 --session lc1 --id cal-1\n"
             "  calibctl calibrate hand-1 --session s1 --joints FFJ3,MFJ3 --no-wait\n"
             "Exit status: 0 when the job succeeded; 10 + its error code when it failed\n"
             "(e.g. 19 FAILED_PRECONDITION); 11 when it was cancelled.");
  cmd->callback(
      [&ctx, flags] { ctx.action = [&ctx, flags] { return RunCalibrate(ctx, *flags); }; });
}

}  // namespace calib::calibctl
