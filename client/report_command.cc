// calibctl report CALIBRATION [--out FILE] [--session S] [--no-samples].

#include "client/report_command.h"

#include <CLI/CLI.hpp>
#include <iostream>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "formats/batching.h"
#include "client/calibration_commands.h"
#include "formats/csv.h"
#include "client/report/report_html.h"

namespace calib::calibctl {
namespace {

struct ReportFlags {
  std::string calibration;
  std::string out;
  std::string session;
  bool no_samples = false;
};

// The sensor samples of `session` (ReadSamples; the mocap blocks are dropped
// as they arrive: the report needs only the raw values).
absl::StatusOr<formats::SensorTable> ReadSensorSamples(client::Connection& connection,
                                                      const std::string& session) {
  // No deadline: a long session takes a while; the stream ends on its own.
  grpc::ClientContext context;
  calib::v1::ReadSamplesRequest request;
  request.set_session(session);
  std::unique_ptr<grpc::ClientReader<calib::v1::SampleBatch>> reader =
      connection.calib().ReadSamples(&context, request);
  formats::SampleCollector collector;
  calib::v1::SampleBatch batch;
  int64_t batches = 0;
  absl::Status collected;
  while (reader->Read(&batch)) {
    if (batch.seq() != batches) {
      collected =
          absl::DataLossError(absl::StrCat("reading samples of ", session, ": server sent batch ",
                                           batch.seq(), ", expected ", batches));
      break;
    }
    batch.clear_mocap();
    collected = collector.Add(batch);
    if (!collected.ok()) break;
    ++batches;
  }
  if (!collected.ok()) {
    context.TryCancel();
    reader->Finish();
    return collected;
  }
  if (absl::Status status = client::ToAbslStatus(reader->Finish()); !status.ok()) {
    return absl::Status(status.code(),
                        absl::StrCat("reading samples of ", session, ": ", status.message()));
  }
  return collector.TakeSensors();
}

absl::Status RunReport(CommandContext& ctx, const ReportFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  const std::string robot_name = name->substr(0, name->find("/calibrations/"));
  std::string plotted;
  if (!flags.session.empty()) {
    absl::StatusOr<std::string> session = SessionOfRobot(robot_name, flags.session);
    if (!session.ok()) return session.status();
    plotted = *session;
  }
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  report::ReportInput input;
  {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::GetCalibrationRequest request;
    request.set_name(*name);
    absl::Status status = client::ToAbslStatus(
        (*connection)->calib().GetCalibration(&context, request, &input.calibration));
    if (!status.ok()) return status;
  }
  if (input.calibration.state() != calib::v1::Calibration::SUCCEEDED) {
    return absl::FailedPreconditionError(
        absl::StrCat(*name, " is ", StateName(input.calibration.state()),
                     ": only a succeeded calibration has a result to report"));
  }
  {
    // The angles make the result large (~1.5 MB per tracking session,
    // SessionAngles): allow more than one small call's deadline.
    grpc::ClientContext context;
    client::SetTimeout(&context, absl::Seconds(std::max(ctx.flags.timeout_s, 120.0)));
    calib::v1::GetCalibrationResultRequest request;
    request.set_name(*name);
    request.set_include_angles(true);
    absl::Status status = client::ToAbslStatus(
        (*connection)->calib().GetCalibrationResult(&context, request, &input.result));
    if (!status.ok()) return status;
  }
  {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::GetRobotRequest request;
    request.set_name(robot_name);
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().GetRobot(&context, request, &input.robot));
    if (!status.ok()) return status;
  }
  if (plotted.empty() && input.result.angles_size() > 0) {
    plotted = input.result.angles(0).session();
  }
  input.plotted_session = plotted;
  if (flags.no_samples) {
    input.sensors_note = "--no-samples: the sensor samples were not read.";
  } else if (!plotted.empty()) {
    absl::StatusOr<formats::SensorTable> sensors = ReadSensorSamples(**connection, plotted);
    if (!sensors.ok()) return sensors.status();
    input.sensors = *std::move(sensors);
  }
  input.generator =
      absl::StrCat("calibctl report, ",
                   absl::FormatTime("%Y-%m-%d %H:%M:%S UTC", absl::Now(), absl::UTCTimeZone()));

  absl::StatusOr<std::string> html = report::BuildReportHtml(input);
  if (!html.ok()) return html.status();
  if (flags.out == "-") {
    std::cout << *html;
    return absl::OkStatus();
  }
  const std::string path = flags.out.empty()
                               ? absl::StrCat(name->substr(name->rfind('/') + 1), "-report.html")
                               : flags.out;
  if (absl::Status status = formats::WriteFileAtomically(path, *html); !status.ok()) return status;
  if (ctx.flags.json) {
    nlohmann::json json = {{"calibration", *name},
                           {"file", path},
                           {"bytes", html->size()},
                           {"joints", input.result.joints_size()},
                           {"loop_tests", input.result.loop_test_size()},
                           {"plotted_session", plotted},
                           {"sensor_samples", input.sensors.samples()}};
    std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    return absl::OkStatus();
  }
  std::cout << "wrote " << path << " (" << FormatBytes(static_cast<int64_t>(html->size()))
            << "): " << input.result.joints_size() << " joints, " << input.result.loop_test_size()
            << " loop tests";
  if (!plotted.empty()) {
    std::cout << ", angles over time from " << plotted;
    if (!flags.no_samples) std::cout << " (" << input.sensors.samples() << " sensor samples)";
  }
  std::cout << "\n";
  return absl::OkStatus();
}

}  // namespace

void AddReportCommand(CLI::App& app, CommandContext& ctx) {
  auto flags = std::make_shared<ReportFlags>();
  CLI::App* report = app.add_subcommand(
      "report",
      "Write a self-contained HTML report of a succeeded calibration: per joint the angle over "
      "time and the calibration curve (manual vs new), the loop test, the markers.");
  report
      ->add_option("CALIBRATION", flags->calibration,
                   "hand-1/cal-1 or robots/hand-1/calibrations/cal-1")
      ->required();
  report->add_option("--out", flags->out,
                     "file to write; default CAL-report.html in the current directory; '-': "
                     "stdout");
  report->add_option("--session", flags->session,
                     "tracking session plotted over time (s1, hand-1/s1 or "
                     "robots/hand-1/sessions/s1); default: the result's first");
  report->add_flag("--no-samples", flags->no_samples,
                   "do not read the session's sensor samples: the time plots then show only "
                   "the marker estimate");
  SetExample(report,
             "  calibctl report hand-1/cal-1 --out cal-1.html\n"
             "  calibctl report hand-1/cal-1 --session tracking-2 --out cal-1-t2.html");
  report->callback(
      [&ctx, flags] { ctx.action = [&ctx, flags] { return RunReport(ctx, *flags); }; });
}

}  // namespace calib::calibctl
