// calibctl calibration list|show|cancel|export and calibctl validate, and the
// report `calibration show` and `calibrate` print.

#include "client/calibration_commands.h"

#include <google/protobuf/util/json_util.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "calib/pipeline/stage_proto.h"

namespace calib::calibctl {
namespace {

using calib::v1::Calibration;
using calib::v1::CalibrationResult;

// The protobuf JSON of `message` (as PrintJson prints it), parsed, so that
// two messages can be printed as one JSON document.
nlohmann::json ProtoJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  if (!google::protobuf::util::MessageToJsonString(message, &text, options).ok()) return nullptr;
  return nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
}

std::string Mm(double metres) { return absl::StrFormat("%.2f", metres * 1e3); }

std::string Percent(double fraction) {
  return absl::StrFormat("%d%%", static_cast<int>(std::floor(fraction * 100 + 1e-9)));
}

bool IsSet(const google::protobuf::Timestamp& t) { return t.seconds() != 0 || t.nanos() != 0; }

absl::Duration Between(const google::protobuf::Timestamp& from,
                       const google::protobuf::Timestamp& to) {
  return absl::Seconds(to.seconds() - from.seconds()) +
         absl::Nanoseconds(to.nanos() - from.nanos());
}

std::string SummaryLine(const calib::v1::CalibrationSummary& s) {
  std::string line = absl::StrFormat(
      "%d joints calibrated, %d kept manual; marker residual %s mm RMS; clock offset %.1f ms",
      s.joints_calibrated(), s.joints_kept_manual(), Mm(s.residual_rms_m()),
      s.clock_offset_s() * 1e3);
  // Both zero: no loop-closure session took part.
  if (s.loop_mean_manual_m() != 0 || s.loop_mean_new_m() != 0) {
    absl::StrAppend(&line, "; loop test mean ", Mm(s.loop_mean_manual_m()), " -> ",
                    Mm(s.loop_mean_new_m()), " mm");
  }
  absl::StrAppend(&line, "; ", s.warnings(), " warning", s.warnings() == 1 ? "" : "s");
  return line;
}

std::string ErrorLine(const Calibration& c) {
  return absl::StrCat(absl::StatusCodeToString(static_cast<absl::StatusCode>(c.error_code())), ": ",
                      c.error_message());
}

void PrintCalibration(const Calibration& c) {
  std::cout << c.name() << "\n";
  std::cout << "  state:      " << StateName(c.state()) << "\n";
  std::cout << "  stage:      " << pipeline::StageProtoName(c.current_stage()) << " ("
            << Percent(c.progress()) << ")\n";
  std::cout << "  sessions:   " << absl::StrJoin(c.sessions(), ", ") << "\n";
  const calib::v1::CalibrationOptions& o = c.options();
  std::vector<std::string> options;
  if (o.joints_size() > 0) options.push_back("joints " + absl::StrJoin(o.joints(), ","));
  if (o.max_iterations() > 0)
    options.push_back(absl::StrCat("max iterations ", o.max_iterations()));
  if (o.tolerance() > 0) options.push_back(absl::StrCat("tolerance ", o.tolerance()));
  if (o.has_clock_offset_s()) {
    options.push_back(absl::StrFormat("clock offset %g ms", o.clock_offset_s() * 1e3));
  }
  if (o.skip_loop_closure()) options.push_back("skip loop closure");
  if (!options.empty()) std::cout << "  options:    " << absl::StrJoin(options, "; ") << "\n";
  std::cout << "  created:    " << FormatTime(c.create_time()) << "\n";
  std::cout << "  started:    " << FormatTime(c.start_time()) << "\n";
  std::cout << "  finished:   " << FormatTime(c.finish_time());
  if (IsSet(c.start_time()) && IsSet(c.finish_time())) {
    std::cout << " (ran " << FormatClock(Between(c.start_time(), c.finish_time())) << ")";
  }
  std::cout << "\n";
  std::cout << "  attempts:   " << c.attempts() << "\n";
  if (c.state() == Calibration::FAILED) std::cout << "  error:      " << ErrorLine(c) << "\n";
  if (c.state() == Calibration::SUCCEEDED) {
    std::cout << "  summary:    " << SummaryLine(c.summary()) << "\n";
  }
}

std::string Deg(double value) { return absl::StrFormat("%.3f", value); }

void PrintJoints(const CalibrationResult& result) {
  std::cout << "\njoints (" << result.joints_size() << "):\n";
  Table table({"  JOINT", "KIND", "STATUS", "RESIDUAL (deg)", "SAMPLES", "COVERAGE",
               "CHANGE VS MANUAL (deg)", "1-SIGMA RMS (deg)", "ZERO 1-SIGMA (deg)", "WARNINGS"});
  for (const calib::v1::JointResult& j : result.joints()) {
    const bool fitted = j.joint_status() == calib::v1::JOINT_OK;
    const std::string status(pipeline::JointStatusProtoName(j.joint_status()));
    table.AddRow({"  " + j.joint(), calib::v1::SensorKind_Name(j.kind()),
                  j.loop_corrected() ? status + " (loop)" : status,
                  fitted ? Deg(j.residual_rms_deg()) : "-", absl::StrCat(j.samples()),
                  j.samples() > 0 ? Percent(j.covered_range_fraction()) : "-",
                  fitted ? Deg(j.max_change_vs_manual_deg()) : "-",
                  j.sigma_band_size() > 0 ? Deg(j.sigma_rms_deg()) : "-",
                  fitted ? Deg(j.zero_sigma_deg()) : "-", absl::StrCat(j.warnings_size())});
  }
  table.Print(std::cout);
}

std::vector<std::string> LoopRow(const std::string& session, const std::string& tips,
                                 const std::string& tables, const calib::v1::LoopTestStats& s) {
  return {session,          tips,          tables,       absl::StrCat(s.frames()), Mm(s.mean_m()),
          Mm(s.median_m()), Mm(s.p95_m()), Mm(s.max_m())};
}

// Rows "manual" and `label` (the calibrated tables) of one loop test; a
// manual side the server did not compute (no frames) is left out.
void AddLoopRows(Table& table, const calib::v1::LoopTestResult& loop, const std::string& indent,
                 const std::string& label) {
  const std::string tips = absl::StrCat(loop.thumb(), "-", loop.finger());
  bool first = true;
  if (loop.manual().frames() > 0) {
    table.AddRow(LoopRow(indent + loop.session(), tips, "manual", loop.manual()));
    first = false;
  }
  table.AddRow(LoopRow(first ? indent + loop.session() : indent, first ? tips : "", label,
                       loop.calibrated()));
}

// How well the MJCF fits the markers: the mismatching bodies, whether
// kinematic identification ran, and its largest corrections.
void PrintModelFidelity(const calib::v1::ModelFidelity& m) {
  constexpr size_t kLargest = 5;
  std::cout << "\nmodel fidelity: ";
  std::vector<const calib::v1::BodyConsistency*> mismatching;
  for (const calib::v1::BodyConsistency& b : m.nominal().bodies()) {
    if (b.mismatch()) mismatching.push_back(&b);
  }
  if (mismatching.empty()) {
    std::cout << "the model is consistent with the markers (" << m.nominal().bodies_size()
              << " bodies)\n";
  } else {
    // The most significant first.
    auto sigmas = [](const calib::v1::BodyConsistency* b) {
      return b->excess_sigma() > 0 ? b->excess() / b->excess_sigma() : 0.0;
    };
    std::sort(mismatching.begin(), mismatching.end(),
              [&](const auto* a, const auto* b) { return sigmas(a) > sigmas(b); });
    std::vector<std::string> parts;
    for (size_t i = 0; i < mismatching.size() && i < kLargest; ++i) {
      const calib::v1::BodyConsistency* b = mismatching[i];
      parts.push_back(absl::StrFormat("%s +%.0f%% (%.1f sigma)", b->body(), b->excess() * 100,
                                      sigmas(b)));
    }
    if (mismatching.size() > kLargest) {
      parts.push_back(absl::StrFormat("%d more", mismatching.size() - kLargest));
    }
    std::cout << mismatching.size() << " of " << m.nominal().bodies_size()
              << " bodies mismatch (marker chi2/dof above the reference): "
              << absl::StrJoin(parts, ", ") << "\n";
  }
  if (!m.identification_ran()) {
    std::cout << "  kinematic identification: not run (the export --format mjcf is the MJCF "
                 "unchanged)\n";
    return;
  }
  int identified = 0, corrected_mismatch = 0;
  for (const calib::v1::KinematicCorrection& c : m.corrections()) identified += c.identified();
  for (const calib::v1::BodyConsistency& b : m.corrected().bodies()) corrected_mismatch += b.mismatch();
  std::cout << absl::StrFormat(
      "  kinematic identification: %d corrections, rank %d identified, %d on their own; "
      "after it %d bodies mismatch\n",
      m.corrections_size(), m.identified_rank(), identified, corrected_mismatch);
  // Largest by size in prior sigmas, so tilts and shifts compare.
  std::vector<const calib::v1::KinematicCorrection*> largest;
  for (const calib::v1::KinematicCorrection& c : m.corrections()) {
    if (c.value() != 0 && c.prior_sigma() > 0) largest.push_back(&c);
  }
  std::sort(largest.begin(), largest.end(), [](const auto* a, const auto* b) {
    return std::abs(a->value() / a->prior_sigma()) > std::abs(b->value() / b->prior_sigma());
  });
  if (largest.size() > kLargest) largest.resize(kLargest);
  if (largest.empty()) return;
  Table table({"  CORRECTION", "VALUE", "1-SIGMA", "IDENTIFIED"});
  for (const calib::v1::KinematicCorrection* c : largest) {
    const char* unit = c->unit() == calib::v1::DEG ? " deg" : " mm";
    table.AddRow({"  " + c->name(), absl::StrFormat("%.3f%s", c->value(), unit),
                  absl::StrFormat("%.3f%s", c->posterior_sigma(), unit),
                  c->identified() ? "yes" : "combined"});
  }
  table.Print(std::cout);
}

void PrintResult(const CalibrationResult& result) {
  PrintJoints(result);
  if (result.has_model()) PrintModelFidelity(result.model());
  if (result.loop_test_size() > 0) {
    std::cout << "\nloop test (fingertip contact error, mm):\n";
    Table table({"  SESSION", "TIPS", "TABLES", "FRAMES", "MEAN", "MEDIAN", "P95", "MAX"});
    for (const calib::v1::LoopTestResult& loop : result.loop_test())
      AddLoopRows(table, loop, "  ", "new");
    table.Print(std::cout);
  }
  if (result.rotation_size() == 9 && result.translation_m_size() == 3) {
    const auto& r = result.rotation();
    // The rotation angle is an at-a-glance check that the mocap frame is
    // the expected one (e.g. ~0 deg when the hand's base is the mocap origin).
    const double cos_angle = std::clamp((r[0] + r[4] + r[8] - 1) / 2, -1.0, 1.0);
    std::cout << "\ntransform (mocap -> model, x_model = R x_mocap + t):\n";
    std::cout << absl::StrFormat(
        "  R = [%.5f %.5f %.5f; %.5f %.5f %.5f; %.5f %.5f %.5f]"
        "  (%.2f deg)\n",
        r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], std::acos(cos_angle) * 180 / M_PI);
    const auto& t = result.translation_m();
    std::cout << absl::StrFormat("  t = [%.2f, %.2f, %.2f] mm\n", t[0] * 1e3, t[1] * 1e3,
                                 t[2] * 1e3);
  }
  std::cout << absl::StrFormat("\nclock offset (sensor - mocap): %.2f ms (%s)\n",
                               result.clock_offset_s() * 1e3,
                               result.clock_offset_estimated() ? "estimated" : "given");
  std::cout << "marker residual: " << Mm(result.residual_rms_m()) << " mm RMS over "
            << result.markers_size() << " markers\n";
  if (result.stage_times_size() > 0) {
    std::vector<std::string> parts;
    for (const calib::v1::StageTime& t : result.stage_times()) {
      parts.push_back(
          absl::StrFormat("%s %.1f s", pipeline::StageProtoName(t.stage()), t.seconds()));
    }
    std::cout << "stage times: " << absl::StrJoin(parts, ", ") << "\n";
  }
  int count = result.warnings_size();
  for (const calib::v1::JointResult& j : result.joints()) count += j.warnings_size();
  if (count > 0) {
    std::cout << "\nwarnings (" << count << "):\n";
    for (const std::string& w : result.warnings()) std::cout << "  - " << w << "\n";
    for (const calib::v1::JointResult& j : result.joints()) {
      for (const std::string& w : j.warnings())
        std::cout << "  - " << j.joint() << ": " << w << "\n";
    }
  }
}

absl::StatusOr<Calibration> GetCalibration(CommandContext& ctx, client::Connection& connection,
                                           const std::string& name) {
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::GetCalibrationRequest request;
  request.set_name(name);
  Calibration calibration;
  absl::Status status =
      client::ToAbslStatus(connection.calib().GetCalibration(&context, request, &calibration));
  if (!status.ok()) return status;
  return calibration;
}

absl::Status RunShow(CommandContext& ctx, const std::string& arg) {
  absl::StatusOr<std::string> name = CalibrationName(arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  absl::StatusOr<Calibration> calibration = GetCalibration(ctx, **connection, *name);
  if (!calibration.ok()) return calibration.status();
  return PrintCalibrationReport(ctx, **connection, *calibration);
}

std::string ResultColumn(const Calibration& c) {
  if (c.state() == Calibration::FAILED) {
    std::string line = ErrorLine(c);
    // A list row stays readable; `show` has the whole message.
    if (line.size() > 60) line = line.substr(0, 57) + "...";
    return line;
  }
  if (c.state() != Calibration::SUCCEEDED) return "-";
  const calib::v1::CalibrationSummary& s = c.summary();
  std::string text =
      absl::StrFormat("%d joints, %s mm RMS", s.joints_calibrated(), Mm(s.residual_rms_m()));
  if (s.loop_mean_manual_m() != 0 || s.loop_mean_new_m() != 0) {
    absl::StrAppend(&text, ", loop ", Mm(s.loop_mean_manual_m()), " -> ", Mm(s.loop_mean_new_m()),
                    " mm");
  }
  return text;
}

absl::Status RunList(CommandContext& ctx, const std::string& robot_arg, const std::string& state) {
  absl::StatusOr<std::string> parent = client::RobotName(robot_arg);
  if (!parent.ok()) return parent.status();
  calib::v1::ListCalibrationsRequest request;
  request.set_parent(*parent);
  request.set_page_size(1000);
  if (!state.empty()) {
    Calibration::State value;
    if (!Calibration::State_Parse(absl::AsciiStrToUpper(state), &value)) {
      return absl::InvalidArgumentError(absl::StrCat("--state ", state, ": not a state"));
    }
    request.set_state(value);
  }
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  calib::v1::ListCalibrationsResponse all;
  do {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::ListCalibrationsResponse page;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().ListCalibrations(&context, request, &page));
    if (!status.ok()) return status;
    for (Calibration& c : *page.mutable_calibrations()) *all.add_calibrations() = std::move(c);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());

  if (ctx.flags.json) {
    PrintJson(all);
    return absl::OkStatus();
  }
  if (all.calibrations_size() == 0) {
    std::cout << "no " << (state.empty() ? "" : absl::AsciiStrToLower(state) + " ")
              << "calibrations in " << *parent << "\n";
    return absl::OkStatus();
  }
  Table table({"NAME", "STATE", "STAGE", "PROGRESS", "ATTEMPTS", "CREATED", "RESULT"});
  for (const Calibration& c : all.calibrations()) {
    table.AddRow({c.name(), StateName(c.state()),
                  std::string(pipeline::StageProtoName(c.current_stage())), Percent(c.progress()),
                  absl::StrCat(c.attempts()), FormatTime(c.create_time()), ResultColumn(c)});
  }
  table.Print(std::cout);
  return absl::OkStatus();
}

absl::Status RunCancel(CommandContext& ctx, const std::string& arg) {
  absl::StatusOr<std::string> name = CalibrationName(arg);
  if (!name.ok()) return name.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::CancelCalibrationRequest request;
  request.set_name(*name);
  Calibration c;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().CancelCalibration(&context, request, &c));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(c);
  } else if (c.state() == Calibration::CANCELLED) {
    std::cout << "cancelled " << c.name() << "\n";
  } else if (c.state() == Calibration::RUNNING || c.state() == Calibration::QUEUED) {
    // A running job is stopped by its worker, at its next progress report.
    std::cout << "cancel requested: " << c.name() << " is " << StateName(c.state()) << " (stage "
              << pipeline::StageProtoName(c.current_stage())
              << ") and stops at its next progress report\n";
  } else {
    std::cout << c.name() << " already " << StateName(c.state()) << ": nothing to cancel\n";
  }
  return absl::OkStatus();
}

struct ExportFlags {
  std::string calibration;
  std::string format;
  std::string out;
  double max_error_deg = 0.05;
  bool max_error_given = false;
};

absl::Status WriteFile(const std::string& path, const std::string& content) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for writing"));
  file << content;
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

absl::Status RunExport(CommandContext& ctx, const ExportFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  calib::v1::ExportCalibrationRequest request;
  request.set_name(*name);
  if (flags.format == "json") {
    request.set_format(calib::v1::ExportCalibrationRequest::JSON);
  } else if (flags.format == "shadow-yaml") {
    request.set_format(calib::v1::ExportCalibrationRequest::SHADOW_YAML);
    request.set_max_interpolation_error_deg(flags.max_error_deg);
  } else if (flags.format == "mjcf") {
    request.set_format(calib::v1::ExportCalibrationRequest::MJCF);
  } else {
    request.set_format(calib::v1::ExportCalibrationRequest::PAPER);
  }
  if (flags.max_error_given && flags.format != "shadow-yaml") {
    return absl::InvalidArgumentError("--max-error-deg applies to --format shadow-yaml only");
  }
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::ExportCalibrationResponse response;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().ExportCalibration(&context, request, &response));
  if (!status.ok()) return status;

  if (flags.out == "-") {
    std::cout << response.content();
    return absl::OkStatus();
  }
  const std::string path = flags.out.empty() ? response.file_name() : flags.out;
  if (path.empty()) return absl::InternalError("the server suggested no file name; give --out");
  if (absl::Status written = WriteFile(path, response.content()); !written.ok()) return written;
  if (ctx.flags.json) {
    // The content is in the file; file_name says where.
    response.clear_content();
    response.set_file_name(path);
    PrintJson(response);
    return absl::OkStatus();
  }
  std::cout << "wrote " << path << " ("
            << FormatBytes(static_cast<int64_t>(response.content().size())) << ")\n";
  if (request.format() == calib::v1::ExportCalibrationRequest::SHADOW_YAML) {
    std::cout << absl::StrFormat(
        "  max table points: %d (the longest joint table)\n"
        "  max interpolation error: %.4f deg (bound %g deg)\n",
        response.max_table_points(), response.max_interpolation_error_deg(), flags.max_error_deg);
  }
  return absl::OkStatus();
}

struct ValidateFlags {
  std::string calibration;
  std::string session;
  std::optional<double> clock_offset_ms;
};

absl::Status RunValidate(CommandContext& ctx, const ValidateFlags& flags) {
  absl::StatusOr<std::string> name = CalibrationName(flags.calibration);
  if (!name.ok()) return name.status();
  const std::string robot = name->substr(0, name->find("/calibrations/"));
  absl::StatusOr<std::string> session = SessionOfRobot(robot, flags.session);
  if (!session.ok()) return session.status();
  calib::v1::ValidateCalibrationRequest request;
  request.set_calibration(*name);
  request.set_session(*session);
  if (flags.clock_offset_ms) request.set_clock_offset_s(*flags.clock_offset_ms / 1e3);
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  // The loop test replays the whole session: allow it more than one call's
  // usual deadline.
  grpc::ClientContext context;
  client::SetTimeout(&context, absl::Seconds(std::max(ctx.flags.timeout_s, 300.0)));
  calib::v1::LoopTestResult result;
  absl::Status status =
      client::ToAbslStatus((*connection)->calib().ValidateCalibration(&context, request, &result));
  if (!status.ok()) return status;
  if (ctx.flags.json) {
    PrintJson(result);
    return absl::OkStatus();
  }
  std::cout << "loop test of " << *name << " on " << result.session() << " (" << result.thumb()
            << " against " << result.finger() << "), fingertip contact error in mm:\n";
  Table table({"  SESSION", "TIPS", "TABLES", "FRAMES", "MEAN", "MEDIAN", "P95", "MAX"});
  // The tables tested: the calibration's id, or "manual".
  AddLoopRows(table, result, "  ", name->substr(name->rfind('/') + 1));
  table.Print(std::cout);
  return absl::OkStatus();
}

const char kCalibrationHelp[] = "hand-1/cal-1 or robots/hand-1/calibrations/cal-1";

}  // namespace

absl::StatusOr<std::string> CalibrationName(absl::string_view text) {
  std::vector<absl::string_view> parts = absl::StrSplit(text, '/');
  auto valid = [](absl::string_view s) { return !s.empty(); };
  if (parts.size() == 4 && parts[0] == "robots" && parts[2] == "calibrations" && valid(parts[1]) &&
      valid(parts[3])) {
    return std::string(text);
  }
  if (parts.size() == 2 && valid(parts[0]) && valid(parts[1])) {
    return absl::StrCat("robots/", parts[0], "/calibrations/", parts[1]);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("calibration '", text,
                   "': expected ROBOT/CALIBRATION or robots/ROBOT/calibrations/CALIBRATION, e.g. "
                   "hand-1/cal-1"));
}

absl::StatusOr<std::string> SessionOfRobot(const std::string& robot_name, absl::string_view text) {
  if (!text.empty() && !absl::StrContains(text, '/')) {
    return absl::StrCat(robot_name, "/sessions/", text);
  }
  return client::SessionName(text);
}

std::string StateName(Calibration::State state) {
  return absl::AsciiStrToLower(Calibration::State_Name(state));
}

absl::Status TerminalStatus(const Calibration& c) {
  switch (c.state()) {
    case Calibration::SUCCEEDED:
      return absl::OkStatus();
    case Calibration::FAILED: {
      // The job's own code, so scripts see why it failed in the exit status.
      absl::StatusCode code = static_cast<absl::StatusCode>(c.error_code());
      if (c.error_code() <= 0 || c.error_code() > 16) code = absl::StatusCode::kUnknown;
      return absl::Status(code, absl::StrCat(c.name(), " failed: ", c.error_message()));
    }
    case Calibration::CANCELLED:
      return absl::CancelledError(absl::StrCat(c.name(), " was cancelled"));
    default:
      return absl::InternalError(absl::StrCat(c.name(), " is still ", StateName(c.state())));
  }
}

absl::Status PrintCalibrationReport(CommandContext& ctx, client::Connection& connection,
                                    const Calibration& calibration) {
  std::optional<CalibrationResult> result;
  if (calibration.state() == Calibration::SUCCEEDED) {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::GetCalibrationResultRequest request;
    request.set_name(calibration.name());
    CalibrationResult response;
    absl::Status status =
        client::ToAbslStatus(connection.calib().GetCalibrationResult(&context, request, &response));
    if (!status.ok()) return status;
    result = std::move(response);
  }
  if (ctx.flags.json) {
    nlohmann::json json = {{"calibration", ProtoJson(calibration)},
                           {"result", result ? ProtoJson(*result) : nlohmann::json(nullptr)}};
    std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    return absl::OkStatus();
  }
  PrintCalibration(calibration);
  if (result) PrintResult(*result);
  return absl::OkStatus();
}

void AddCalibrationCommands(CLI::App& app, CommandContext& ctx) {
  CLI::App* group = app.add_subcommand(
      "calibration", "List, show, cancel and export calibrations (see also calibrate, validate).");
  group->require_subcommand(1);
  SetExample(group, "  calibctl calibration list hand-1\n  calibctl calibration show hand-1/cal-1");

  auto robot = std::make_shared<std::string>();
  auto state = std::make_shared<std::string>();
  CLI::App* list = group->add_subcommand("list", "List the calibrations of a robot.");
  list->add_option("ROBOT", *robot, "hand-1 or robots/hand-1")->required();
  list->add_option("--state", *state, "only calibrations in this state")
      ->check(CLI::IsMember({"queued", "running", "succeeded", "failed", "cancelled"},
                            CLI::ignore_case));
  SetExample(list, "  calibctl calibration list hand-1 --state succeeded");
  list->callback([&ctx, robot, state] {
    ctx.action = [&ctx, robot, state] { return RunList(ctx, *robot, *state); };
  });

  auto show_name = std::make_shared<std::string>();
  CLI::App* show = group->add_subcommand(
      "show",
      "Show a calibration: state, stage, times, summary; when it succeeded also the per-joint "
      "results, the loop test per session, the mocap transform, the marker residual and the "
      "warnings.");
  show->add_option("CALIBRATION", *show_name, kCalibrationHelp)->required();
  SetExample(show,
             "  calibctl calibration show hand-1/cal-1\n"
             "  calibctl --json calibration show robots/hand-1/calibrations/cal-1 | jq .result");
  show->callback(
      [&ctx, show_name] { ctx.action = [&ctx, show_name] { return RunShow(ctx, *show_name); }; });

  auto cancel_name = std::make_shared<std::string>();
  CLI::App* cancel = group->add_subcommand(
      "cancel",
      "Cancel a queued or running calibration (a running one stops at its next progress report).");
  cancel->add_option("CALIBRATION", *cancel_name, kCalibrationHelp)->required();
  SetExample(cancel, "  calibctl calibration cancel hand-1/cal-1");
  cancel->callback([&ctx, cancel_name] {
    ctx.action = [&ctx, cancel_name] { return RunCancel(ctx, *cancel_name); };
  });

  auto ex = std::make_shared<ExportFlags>();
  CLI::App* exp = group->add_subcommand(
      "export",
      "Write a succeeded calibration to a file: calib JSON, Shadow calibration.yaml, "
      "the paper's parameter form, or the robot's MJCF with the identified kinematic "
      "corrections.");
  exp->add_option("CALIBRATION", ex->calibration, kCalibrationHelp)->required();
  exp->add_option("--format", ex->format,
                  "json: calib's schema (docs/export.md); shadow-yaml: Shadow calibration.yaml "
                  "tables; paper: curve coefficients and corrections; mjcf: the robot's MJCF with "
                  "the corrected body positions and joint axes")
      ->required()
      ->check(CLI::IsMember({"json", "shadow-yaml", "paper", "mjcf"}));
  exp->add_option("--out", ex->out,
                  "file to write; default: the server's name (CAL.json, calibration.yaml, "
                  "CAL.paper.yaml, ROBOT_corrected.xml) in the current directory; '-': stdout");
  exp->add_option_function<double>(
         "--max-error-deg",
         [ex](double value) {
           ex->max_error_deg = value;
           ex->max_error_given = true;
         },
         "shadow-yaml: bound on the table's interpolation error, degrees (default 0.05)")
      ->check(CLI::Range(0.001, 5.0));
  SetExample(
      exp,
      "  calibctl calibration export hand-1/cal-1 --format shadow-yaml --max-error-deg 0.02\n"
      "  calibctl calibration export hand-1/cal-1 --format json --out cal-1.json\n"
      "  calibctl calibration export hand-1/cal-1 --format mjcf");
  exp->callback([&ctx, ex] { ctx.action = [&ctx, ex] { return RunExport(ctx, *ex); }; });

  auto va = std::make_shared<ValidateFlags>();
  CLI::App* validate = app.add_subcommand(
      "validate",
      "Run the fingertip loop test of a calibration (or of the robot's manual tables, "
      "ROBOT/manual) on a loop-closure session; prints the contact error in mm.");
  validate
      ->add_option("CALIBRATION", va->calibration,
                   "hand-1/cal-1, robots/hand-1/calibrations/cal-1, or hand-1/manual")
      ->required();
  validate
      ->add_option("--session", va->session,
                   "LOOP_CLOSURE session of the same robot: lc1, hand-1/lc1 or "
                   "robots/hand-1/sessions/lc1")
      ->required();
  validate->add_option_function<double>(
      "--clock-offset-ms", [va](double value) { va->clock_offset_ms = value; },
      "sensor - mocap clock offset; default: the calibration's (0 for manual)");
  SetExample(validate,
             "  calibctl validate hand-1/cal-1 --session lc1\n"
             "  calibctl validate hand-1/manual --session lc1   # the manual tables, to compare");
  validate->callback([&ctx, va] { ctx.action = [&ctx, va] { return RunValidate(ctx, *va); }; });
}

}  // namespace calib::calibctl
