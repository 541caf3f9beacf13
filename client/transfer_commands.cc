// calibctl upload and download: CSV files in and out of a session; C3D mocap
// files in (mapped to the robot's markers, formats/c3d_mocap.h).

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "calib/io/c3d.h"
#include "formats/batching.h"
#include "formats/c3d_mocap.h"
#include "client/cli_common.h"
#include "formats/csv.h"
#include "client/progress.h"
#include "client/uploader.h"

namespace calib::calibctl {
namespace {

// Upload flags beyond UploadFlags: how to read the --mocap file.
struct MocapSourceFlags {
  // "auto" (by extension: .c3d is C3D, anything else CSV), "csv" or "c3d".
  std::string format = "auto";
  bool allow_missing_markers = false;
  // Whether --mocap-units was given (it applies to CSV only).
  bool units_given = false;
};

bool IsC3d(const std::string& path, const MocapSourceFlags& source) {
  if (source.format != "auto") return source.format == "c3d";
  return absl::EndsWithIgnoreCase(path, ".c3d");
}

struct DownloadFlags {
  std::string session;
  std::string mocap_path;
  std::string sensors_path;
  std::string mocap_units = "mm";
};

// Names in `columns` that `known` lacks, for a check before uploading.
std::vector<std::string> Unknown(const std::vector<std::string>& columns,
                                 const std::set<std::string>& known) {
  std::vector<std::string> unknown;
  for (const std::string& column : columns) {
    if (!known.contains(column)) unknown.push_back(column);
  }
  return unknown;
}

// The robot a session belongs to, fetched on first use: the C3D marker map
// and the CSV column check both need it, and one upload asks once.
class SessionRobot {
 public:
  SessionRobot(CommandContext& ctx, client::Connection& connection, std::string session)
      : ctx_(ctx), connection_(connection), session_(std::move(session)) {}

  const absl::StatusOr<calib::v1::Robot>& Get() {
    if (!robot_) {
      grpc::ClientContext context;
      ctx_.Prepare(&context);
      calib::v1::GetRobotRequest request;
      request.set_name(client::ParentOfSession(session_));
      calib::v1::Robot robot;
      absl::Status status =
          client::ToAbslStatus(connection_.calib().GetRobot(&context, request, &robot));
      robot_ = status.ok() ? absl::StatusOr<calib::v1::Robot>(std::move(robot))
                           : absl::StatusOr<calib::v1::Robot>(status);
    }
    return *robot_;
  }

 private:
  CommandContext& ctx_;
  client::Connection& connection_;
  std::string session_;
  std::optional<absl::StatusOr<calib::v1::Robot>> robot_;
};

// Checks the CSV columns against the robot config, so that a typo fails
// before anything is sent, with the ids the robot does know. The server
// checks again; this is only for a clearer message. Skipped when the robot
// cannot be read (e.g. a token without read access) or lists no ids.
absl::Status CheckColumns(SessionRobot& session_robot, const UploadFlags& flags,
                          const formats::MocapTable* mocap, const formats::SensorTable* sensors) {
  const absl::StatusOr<calib::v1::Robot>& got = session_robot.Get();
  if (got.status().code() == absl::StatusCode::kPermissionDenied) return absl::OkStatus();
  if (!got.ok()) return got.status();
  const calib::v1::Robot& robot = *got;

  std::set<std::string> markers, joints;
  for (const calib::v1::Marker& marker : robot.config().markers()) markers.insert(marker.id());
  for (const calib::v1::JointSensor& sensor : robot.config().sensors())
    joints.insert(sensor.joint());
  if (mocap != nullptr && !markers.empty()) {
    if (std::vector<std::string> unknown = Unknown(mocap->marker_ids, markers); !unknown.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          flags.mocap_path, ": marker ids not in the config of ", robot.name(), ": ",
          absl::StrJoin(unknown, ", "), " (it has: ", absl::StrJoin(markers, ", "), ")"));
    }
  }
  if (sensors != nullptr && !joints.empty()) {
    if (std::vector<std::string> unknown = Unknown(sensors->joints, joints); !unknown.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(
          flags.sensors_path, ": joints without a sensor in the config of ", robot.name(), ": ",
          absl::StrJoin(unknown, ", "), " (it has: ", absl::StrJoin(joints, ", "), ")"));
    }
  }
  return absl::OkStatus();
}

std::string Span(const std::vector<double>& timestamps_s) {
  if (timestamps_s.empty()) return "empty";
  return absl::StrFormat("%.3f .. %.3f s", timestamps_s.front(), timestamps_s.back());
}

// "C3D Intel float, 450 frames at 50 Hz from frame 1 (0.000 .. 8.980 s), 26
// points, units mm".
std::string DescribeC3d(const io::C3dFile& c3d) {
  const double first_s = (c3d.first_frame - 1) / c3d.rate_hz;
  std::string text = absl::StrFormat(
      "C3D %s %s, %d frames at %g Hz from frame %d (%.3f .. %.3f s), %d points%s, units %s",
      io::C3dProcessorName(c3d.processor), c3d.float_data ? "float" : "int", c3d.frames,
      c3d.rate_hz, c3d.first_frame, first_s, first_s + (c3d.frames - 1) / c3d.rate_hz, c3d.points(),
      c3d.labels_from_file ? "" : " (unlabelled)", c3d.units.empty() ? "mm (assumed)" : c3d.units);
  if (c3d.analog_channels > 0) {
    absl::StrAppend(&text, ", ", c3d.analog_channels, " analog channels (not uploaded)");
  }
  return text;
}

// Fetches the robot (for its marker map) and maps the C3D points to it.
absl::StatusOr<formats::C3dMocap> MapC3d(SessionRobot& session_robot, const std::string& session,
                                        const std::string& path, const io::C3dFile& c3d,
                                        const MocapSourceFlags& source) {
  const absl::StatusOr<calib::v1::Robot>& got = session_robot.Get();
  if (!got.ok()) {
    return absl::Status(got.status().code(),
                        absl::StrCat("reading the marker map of ", client::ParentOfSession(session),
                                     " for ", path, ": ", got.status().message()));
  }
  const calib::v1::Robot& robot = *got;
  const std::vector<formats::C3dMarkerSource> markers = formats::MarkerSources(robot.config());
  formats::C3dMappingOptions options;
  options.allow_missing_markers = source.allow_missing_markers;
  absl::StatusOr<formats::C3dMocap> mocap = formats::MapC3dToMarkers(c3d, markers, path, options);
  if (!mocap.ok() && !source.allow_missing_markers) {
    // Only missing markers? Then say how to upload without them.
    options.allow_missing_markers = true;
    if (absl::StatusOr<formats::C3dMocap> partial =
            formats::MapC3dToMarkers(c3d, markers, path, options);
        partial.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(mocap.status().message(),
                       " (set mocap_label or mocap_index in the robot config, or pass "
                       "--allow-missing-markers to upload the others)"));
    }
  }
  return mocap;
}

void PrintMapping(const formats::C3dMocap& mocap, const io::C3dFile& c3d) {
  std::cout << absl::StrFormat(
      "mapped %d markers to C3D points (%d of the file's %d points not used)\n",
      mocap.matches.size(), mocap.unmapped_points, c3d.points());
  Table table({"  MARKER", "POINT", "LABEL", "BY"});
  for (const formats::C3dMarkerMatch& match : mocap.matches) {
    table.AddRow({"  " + match.marker_id, absl::StrCat(match.point + 1),
                  match.label.empty() ? "-" : match.label,
                  absl::StrCat(formats::C3dMatchByName(match.by),
                               match.ignoring_case ? " (ignoring case)" : "")});
  }
  table.Print(std::cout);
  if (!mocap.missing.empty()) {
    std::cout << absl::StrFormat("  %d markers not in the file, not uploaded: %s\n",
                                 mocap.missing.size(), absl::StrJoin(mocap.missing, ", "));
  }
}

nlohmann::json C3dJson(const formats::C3dMocap& mocap, const io::C3dFile& c3d) {
  nlohmann::json matches = nlohmann::json::array();
  for (const formats::C3dMarkerMatch& match : mocap.matches) {
    matches.push_back({{"marker", match.marker_id},
                       {"point", match.point + 1},
                       {"label", match.label},
                       {"by", std::string(formats::C3dMatchByName(match.by))},
                       {"ignoring_case", match.ignoring_case}});
  }
  return {{"format", "c3d"},
          {"frames", c3d.frames},
          {"first_frame", c3d.first_frame},
          {"rate_hz", c3d.rate_hz},
          {"points", c3d.points()},
          {"labels_from_file", c3d.labels_from_file},
          {"units", c3d.units},
          {"processor", std::string(io::C3dProcessorName(c3d.processor))},
          {"float_data", c3d.float_data},
          {"analog_channels", c3d.analog_channels},
          {"markers", matches},
          {"missing_markers", mocap.missing},
          {"unmapped_points", mocap.unmapped_points},
          {"warnings", c3d.warnings}};
}

// With `json_out`, the JSON summary goes there and nothing is printed.
absl::Status RunUpload(CommandContext& ctx, const UploadFlags& flags,
                       const MocapSourceFlags& source, nlohmann::json* json_out = nullptr) {
  absl::StatusOr<std::string> session = client::SessionName(flags.session);
  if (!session.ok()) return session.status();
  if (flags.mocap_path.empty() && flags.sensors_path.empty()) {
    return absl::InvalidArgumentError("nothing to upload: give --mocap FILE and/or --sensors FILE");
  }
  absl::StatusOr<formats::LengthUnit> unit = formats::ParseLengthUnit(flags.mocap_units);
  if (!unit.ok()) return unit.status();
  const bool human = !ctx.flags.json && json_out == nullptr;

  // Read and check both files before connecting: errors name file and line
  // (or byte, for C3D).
  std::optional<formats::MocapTable> mocap;
  std::optional<formats::SensorTable> sensors;
  std::optional<io::C3dFile> c3d;
  const bool is_c3d = !flags.mocap_path.empty() && IsC3d(flags.mocap_path, source);
  if (is_c3d) {
    if (source.units_given) {
      return absl::InvalidArgumentError(
          absl::StrCat("--mocap-units applies to CSV files; ", flags.mocap_path,
                       " is C3D, whose units come from the file (POINT:UNITS)"));
    }
    const absl::Time start = absl::Now();
    absl::StatusOr<io::C3dFile> file = io::ReadC3dFile(flags.mocap_path);
    if (!file.ok()) return file.status();
    c3d = *std::move(file);
    if (human) {
      std::cout << absl::StrFormat("read %s: %s (%.2f s)\n", flags.mocap_path, DescribeC3d(*c3d),
                                   absl::ToDoubleSeconds(absl::Now() - start));
      for (const std::string& warning : c3d->warnings) {
        std::cout << "  warning: " << warning << "\n";
      }
    }
  } else if (!flags.mocap_path.empty()) {
    const absl::Time start = absl::Now();
    absl::StatusOr<formats::MocapTable> table = formats::ReadMocapCsv(flags.mocap_path, *unit);
    if (!table.ok()) return table.status();
    mocap = *std::move(table);
    if (human) {
      std::cout << absl::StrFormat(
          "read %s: %d frames x %d markers, %s (%.2f s)\n", flags.mocap_path, mocap->frames(),
          mocap->markers(), Span(mocap->timestamps_s), absl::ToDoubleSeconds(absl::Now() - start));
    }
  }
  if (!flags.sensors_path.empty()) {
    const absl::Time start = absl::Now();
    absl::StatusOr<formats::SensorTable> table = formats::ReadSensorCsv(flags.sensors_path);
    if (!table.ok()) return table.status();
    sensors = *std::move(table);
    if (human) {
      std::cout << absl::StrFormat("read %s: %d samples x %d joints, %s (%.2f s)\n",
                                   flags.sensors_path, sensors->samples(), sensors->joint_count(),
                                   Span(sensors->timestamps_s),
                                   absl::ToDoubleSeconds(absl::Now() - start));
    }
  }
  if (c3d && c3d->frames == 0 && (!sensors || sensors->samples() == 0)) {
    return absl::InvalidArgumentError("nothing to upload: the files have no data rows");
  }

  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  SessionRobot session_robot(ctx, **connection, *session);
  // C3D points become markers through the robot's marker map.
  std::optional<formats::C3dMocap> mapped;
  if (c3d) {
    absl::StatusOr<formats::C3dMocap> result =
        MapC3d(session_robot, *session, flags.mocap_path, *c3d, source);
    if (!result.ok()) return result.status();
    mapped = *std::move(result);
    mocap = std::move(mapped->table);
    if (human) PrintMapping(*mapped, *c3d);
  }
  const formats::MocapTable* mocap_table = mocap ? &*mocap : nullptr;
  const formats::SensorTable* sensor_table = sensors ? &*sensors : nullptr;
  formats::SampleBatcher batcher(mocap_table, sensor_table, flags.batch_frames);
  if (batcher.num_batches() == 0) {
    return absl::InvalidArgumentError("nothing to upload: the files have no data rows");
  }
  // The C3D table's ids come from the config; only CSV columns need checking.
  if (absl::Status status =
          CheckColumns(session_robot, flags, c3d ? nullptr : mocap_table, sensor_table);
      !status.ok()) {
    return status;
  }

  // Stream, with a bar on a terminal and quarter lines otherwise.
  ProgressDisplay display(std::cout, isatty(STDOUT_FILENO) != 0);
  client::UploadOptions options;
  options.resume = flags.resume;
  if (human) {
    options.on_progress = [&display](const client::UploadProgress& p) { display.Update(p); };
  }
  client::Uploader uploader(&(*connection)->calib(), options);
  absl::StatusOr<client::UploadResult> result = uploader.Upload(
      *session, batcher.num_batches(), [&batcher](int64_t seq) { return batcher.Batch(seq); });
  display.Finish();
  if (!result.ok()) {
    const absl::StatusCode code = result.status().code();
    if (code == absl::StatusCode::kUnavailable || code == absl::StatusCode::kDeadlineExceeded ||
        code == absl::StatusCode::kCancelled) {
      return absl::Status(code, absl::StrCat(result.status().message(),
                                             "; run the same upload with --resume to continue"));
    }
    return result.status();
  }

  std::optional<calib::v1::Session> sealed;
  if (flags.seal) {
    grpc::ClientContext context;
    ctx.Prepare(&context);
    calib::v1::SealSessionRequest request;
    request.set_name(*session);
    calib::v1::Session response;
    absl::Status status =
        client::ToAbslStatus((*connection)->calib().SealSession(&context, request, &response));
    if (!status.ok()) return status;
    sealed = std::move(response);
  }

  if (!human) {
    nlohmann::json json = {{"session", *session},
                           {"batches", batcher.num_batches()},
                           {"first_seq", result->first_seq},
                           {"acked_batches", result->acked_batches},
                           {"duplicates", result->duplicates},
                           {"committed_mocap_frames", result->committed_mocap_frames},
                           {"committed_sensor_samples", result->committed_sensor_samples},
                           {"session_mocap_frames", result->session_mocap_frames},
                           {"session_sensor_samples", result->session_sensor_samples},
                           {"attempts", result->attempts},
                           {"elapsed_s", absl::ToDoubleSeconds(result->elapsed)},
                           {"sealed", sealed.has_value()}};
    if (mapped) json["mocap_file"] = C3dJson(*mapped, *c3d);
    if (json_out != nullptr) {
      *json_out = std::move(json);
    } else {
      std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    }
    return absl::OkStatus();
  }
  if (result->first_seq >= batcher.num_batches()) {
    std::cout << *session << " is sealed and already holds all " << batcher.num_batches()
              << " batches: nothing to upload\n";
    return absl::OkStatus();
  }
  if (result->first_seq > 0) {
    std::cout << "resumed at batch " << result->first_seq << " of " << batcher.num_batches()
              << " (re-sending the last committed one as a check)\n";
  }
  std::cout << absl::StrFormat(
      "uploaded %s: %d batches acknowledged (%d duplicates) in %s\n"
      "  committed %d mocap frames, %d sensor samples\n"
      "  session holds %d mocap frames, %d sensor samples\n",
      *session, result->acked_batches, result->duplicates, FormatClock(result->elapsed),
      result->committed_mocap_frames, result->committed_sensor_samples,
      result->session_mocap_frames, result->session_sensor_samples);
  if (result->attempts > 1) {
    std::cout << "  (connection dropped; resumed " << result->attempts - 1 << " time(s))\n";
  }
  if (sealed) std::cout << "sealed " << sealed->name() << "\n";
  return absl::OkStatus();
}

absl::Status RunDownload(CommandContext& ctx, const DownloadFlags& flags) {
  absl::StatusOr<std::string> session = client::SessionName(flags.session);
  if (!session.ok()) return session.status();
  if (flags.mocap_path.empty() && flags.sensors_path.empty()) {
    return absl::InvalidArgumentError("nothing to write: give --mocap FILE and/or --sensors FILE");
  }
  absl::StatusOr<formats::LengthUnit> unit = formats::ParseLengthUnit(flags.mocap_units);
  if (!unit.ok()) return unit.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();

  // No deadline: a long session takes a while; the stream ends on its own.
  grpc::ClientContext context;
  calib::v1::ReadSamplesRequest request;
  request.set_session(*session);
  std::unique_ptr<grpc::ClientReader<calib::v1::SampleBatch>> reader =
      (*connection)->calib().ReadSamples(&context, request);
  formats::SampleCollector collector;
  calib::v1::SampleBatch batch;
  int64_t batches = 0;
  absl::Status collected;
  while (collected.ok() && reader->Read(&batch)) {
    if (batch.seq() != batches) {
      collected = absl::DataLossError(
          absl::StrCat("server sent batch ", batch.seq(), ", expected ", batches));
      break;
    }
    collected = collector.Add(batch);
    ++batches;
  }
  if (!collected.ok()) {
    context.TryCancel();
    reader->Finish();
    return collected;
  }
  if (absl::Status status = client::ToAbslStatus(reader->Finish()); !status.ok()) return status;

  if (!flags.mocap_path.empty()) {
    if (absl::Status status = formats::WriteMocapCsv(collector.mocap(), *unit, flags.mocap_path);
        !status.ok()) {
      return status;
    }
  }
  if (!flags.sensors_path.empty()) {
    if (absl::Status status = formats::WriteSensorCsv(collector.sensors(), flags.sensors_path);
        !status.ok()) {
      return status;
    }
  }
  if (ctx.flags.json) {
    nlohmann::json json = {{"session", *session},
                           {"batches", batches},
                           {"mocap_frames", collector.mocap().frames()},
                           {"markers", collector.mocap().marker_ids},
                           {"sensor_samples", collector.sensors().samples()},
                           {"joints", collector.sensors().joints}};
    std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
    return absl::OkStatus();
  }
  std::cout << absl::StrFormat("downloaded %s: %d batches\n", *session, batches);
  if (!flags.mocap_path.empty()) {
    std::cout << absl::StrFormat("  wrote %s: %d frames x %d markers (%s)\n", flags.mocap_path,
                                 collector.mocap().frames(), collector.mocap().markers(),
                                 flags.mocap_units);
  }
  if (!flags.sensors_path.empty()) {
    std::cout << absl::StrFormat("  wrote %s: %d samples x %d joints\n", flags.sensors_path,
                                 collector.sensors().samples(), collector.sensors().joint_count());
  }
  return absl::OkStatus();
}

}  // namespace

void AddTransferCommands(CLI::App& app, CommandContext& ctx) {
  auto up = std::make_shared<UploadFlags>();
  auto source = std::make_shared<MocapSourceFlags>();
  CLI::App* upload = app.add_subcommand(
      "upload", "Upload mocap (CSV or C3D) and/or sensor CSV files into a session (resumable).");
  upload->add_option("SESSION", up->session, "hand-1/s1 or robots/hand-1/sessions/s1")->required();
  upload
      ->add_option("--mocap", up->mocap_path,
                   "mocap file: CSV (timestamp_s,<marker>.x,<marker>.y,<marker>.z,...) or C3D "
                   "(.c3d)")
      ->check(CLI::ExistingFile);
  upload->add_option("--sensors", up->sensors_path, "sensor CSV: timestamp_s,<joint>,...")
      ->check(CLI::ExistingFile);
  CLI::Option* units =
      upload->add_option("--mocap-units", up->mocap_units, "unit of the mocap CSV coordinates")
          ->check(CLI::IsMember({"mm", "m"}))
          ->capture_default_str();
  upload
      ->add_option("--mocap-format", source->format,
                   "how to read --mocap: auto (.c3d is C3D, else CSV), csv or c3d")
      ->check(CLI::IsMember({"auto", "csv", "c3d"}))
      ->capture_default_str();
  upload->add_flag("--allow-missing-markers", source->allow_missing_markers,
                   "C3D: upload even when some robot markers have no point in the file (they "
                   "are left out; the calibration reports markers it never saw)");
  upload
      ->add_option("--batch-frames", up->batch_frames,
                   "mocap frames per batch; keep it the same when resuming")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 20))
      ->capture_default_str();
  upload->add_flag("--resume", up->resume,
                   "continue where the server's committed batches end (GetUploadStatus)");
  upload->add_flag("--seal", up->seal, "seal the session after a successful upload");
  SetExample(upload,
             "  calibctl upload hand-1/s1 --mocap mocap.csv --sensors sensors.csv --seal\n"
             "  calibctl upload hand-1/s1 --mocap mocap.csv --sensors sensors.csv --resume\n"
             "  calibctl upload hand-1/s1 --mocap walk.c3d --sensors sensors.csv\n"
             "Without --resume every batch is sent; ones the session already holds are\n"
             "acknowledged as duplicates and stored once.\n"
             "A C3D file's points become the robot's markers by each marker's mocap_label,\n"
             "else its mocap_index (1-based point number), else its id (labels trimmed,\n"
             "case-insensitive when unique); positions are converted from POINT:UNITS to\n"
             "metres and frame i is at (first_frame - 1 + i) / rate seconds.");
  upload->callback([&ctx, up, source, units] {
    source->units_given = units->count() > 0;
    ctx.action = [&ctx, up, source] { return RunUpload(ctx, *up, *source); };
  });

  auto down = std::make_shared<DownloadFlags>();
  CLI::App* download =
      app.add_subcommand("download", "Download a session's samples as mocap and sensor CSV files.");
  download->add_option("SESSION", down->session, "hand-1/s1 or robots/hand-1/sessions/s1")
      ->required();
  download->add_option("--mocap", down->mocap_path, "write the mocap frames to this CSV file");
  download->add_option("--sensors", down->sensors_path,
                       "write the sensor samples to this CSV file");
  download->add_option("--mocap-units", down->mocap_units, "unit of the written coordinates")
      ->check(CLI::IsMember({"mm", "m"}))
      ->capture_default_str();
  SetExample(download,
             "  calibctl download hand-1/s1 --mocap out-mocap.csv --sensors out-sensors.csv");
  download->callback(
      [&ctx, down] { ctx.action = [&ctx, down] { return RunDownload(ctx, *down); }; });
}

absl::Status UploadFiles(CommandContext& ctx, const UploadFlags& flags, nlohmann::json* json_out) {
  return RunUpload(ctx, flags, MocapSourceFlags(), json_out);
}

}  // namespace calib::calibctl
