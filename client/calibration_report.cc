// The report `calibration show` and `calibrate` print (job, per-joint
// results, model fidelity, loop tests), the one-line summaries of
// `calibration list`, and the status a finished job ends calibctl with.

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/pipeline/stage_proto.h"
#include "client/calibration_commands.h"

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
  if (c.has_provenance()) {
    const calib::v1::CalibrationProvenance& p = c.provenance();
    std::cout << "  from:       "
              << (p.started_from().empty() ? std::string("no active calibration (manual tables)")
                                           : p.started_from())
              << "; model snapshot "
              << (p.model_sha256().empty() ? std::string("none") : p.model_sha256().substr(0, 12))
              << "; " << p.software_version() << "; created by " << p.created_by() << "\n";
  }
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
      parts.push_back(
          absl::StrFormat("%s +%.0f%% (%.1f sigma)", b->body(), b->excess() * 100, sigmas(b)));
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
  for (const calib::v1::BodyConsistency& b : m.corrected().bodies())
    corrected_mismatch += b.mismatch();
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

}  // namespace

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
      std::string message = absl::StrCat(c.name(), " failed: ", c.error_message());
      // The engine's message names no API; the remedy here names the flag.
      if (c.current_stage() == calib::v1::STAGE_CLOCK_OFFSET) {
        absl::StrAppend(&message,
                        "\n  hint: give the sensor - mocap clock offset: calibctl calibrate ... "
                        "--clock-offset-ms MS");
      }
      return absl::Status(code, message);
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

std::string Percent(double fraction) {
  return absl::StrFormat("%d%%", static_cast<int>(std::floor(fraction * 100 + 1e-9)));
}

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

}  // namespace calib::calibctl
