// calibctl upload and download: CSV files in and out of a session.

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/batching.h"
#include "client/cli_common.h"
#include "client/csv.h"
#include "client/progress.h"
#include "client/uploader.h"

namespace calib::calibctl {
namespace {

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

// Checks the CSV columns against the robot config, so that a typo fails
// before anything is sent, with the ids the robot does know. The server
// checks again; this is only for a clearer message. Skipped when the robot
// cannot be read (e.g. a token without read access) or lists no ids.
absl::Status CheckColumns(CommandContext& ctx, client::Connection& connection,
                          const std::string& session, const UploadFlags& flags,
                          const client::MocapTable* mocap, const client::SensorTable* sensors) {
  grpc::ClientContext context;
  ctx.Prepare(&context);
  calib::v1::GetRobotRequest request;
  request.set_name(client::ParentOfSession(session));
  calib::v1::Robot robot;
  absl::Status status =
      client::ToAbslStatus(connection.calib().GetRobot(&context, request, &robot));
  if (status.code() == absl::StatusCode::kPermissionDenied) return absl::OkStatus();
  if (!status.ok()) return status;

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

absl::Status RunUpload(CommandContext& ctx, const UploadFlags& flags) {
  absl::StatusOr<std::string> session = client::SessionName(flags.session);
  if (!session.ok()) return session.status();
  if (flags.mocap_path.empty() && flags.sensors_path.empty()) {
    return absl::InvalidArgumentError("nothing to upload: give --mocap FILE and/or --sensors FILE");
  }
  absl::StatusOr<client::LengthUnit> unit = client::ParseLengthUnit(flags.mocap_units);
  if (!unit.ok()) return unit.status();
  const bool human = !ctx.flags.json;

  // Read and check both files before connecting: errors name file and line.
  std::optional<client::MocapTable> mocap;
  std::optional<client::SensorTable> sensors;
  if (!flags.mocap_path.empty()) {
    const absl::Time start = absl::Now();
    absl::StatusOr<client::MocapTable> table = client::ReadMocapCsv(flags.mocap_path, *unit);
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
    absl::StatusOr<client::SensorTable> table = client::ReadSensorCsv(flags.sensors_path);
    if (!table.ok()) return table.status();
    sensors = *std::move(table);
    if (human) {
      std::cout << absl::StrFormat("read %s: %d samples x %d joints, %s (%.2f s)\n",
                                   flags.sensors_path, sensors->samples(), sensors->joint_count(),
                                   Span(sensors->timestamps_s),
                                   absl::ToDoubleSeconds(absl::Now() - start));
    }
  }
  const client::MocapTable* mocap_table = mocap ? &*mocap : nullptr;
  const client::SensorTable* sensor_table = sensors ? &*sensors : nullptr;
  client::SampleBatcher batcher(mocap_table, sensor_table, flags.batch_frames);
  if (batcher.num_batches() == 0) {
    return absl::InvalidArgumentError("nothing to upload: the files have no data rows");
  }

  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();
  if (absl::Status status =
          CheckColumns(ctx, **connection, *session, flags, mocap_table, sensor_table);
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
    std::cout << json.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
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
  absl::StatusOr<client::LengthUnit> unit = client::ParseLengthUnit(flags.mocap_units);
  if (!unit.ok()) return unit.status();
  absl::StatusOr<client::Connection*> connection = ctx.Connect();
  if (!connection.ok()) return connection.status();

  // No deadline: a long session takes a while; the stream ends on its own.
  grpc::ClientContext context;
  calib::v1::ReadSamplesRequest request;
  request.set_session(*session);
  std::unique_ptr<grpc::ClientReader<calib::v1::SampleBatch>> reader =
      (*connection)->calib().ReadSamples(&context, request);
  client::SampleCollector collector;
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
    if (absl::Status status = client::WriteMocapCsv(collector.mocap(), *unit, flags.mocap_path);
        !status.ok()) {
      return status;
    }
  }
  if (!flags.sensors_path.empty()) {
    if (absl::Status status = client::WriteSensorCsv(collector.sensors(), flags.sensors_path);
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
  CLI::App* upload = app.add_subcommand(
      "upload", "Upload mocap and/or sensor CSV files into a session (resumable).");
  upload->add_option("SESSION", up->session, "hand-1/s1 or robots/hand-1/sessions/s1")->required();
  upload
      ->add_option("--mocap", up->mocap_path,
                   "mocap CSV: timestamp_s,<marker>.x,<marker>.y,<marker>.z,...")
      ->check(CLI::ExistingFile);
  upload->add_option("--sensors", up->sensors_path, "sensor CSV: timestamp_s,<joint>,...")
      ->check(CLI::ExistingFile);
  upload->add_option("--mocap-units", up->mocap_units, "unit of the mocap coordinates")
      ->check(CLI::IsMember({"mm", "m"}))
      ->capture_default_str();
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
             "Without --resume every batch is sent; ones the session already holds are\n"
             "acknowledged as duplicates and stored once.");
  upload->callback([&ctx, up] { ctx.action = [&ctx, up] { return RunUpload(ctx, *up); }; });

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

absl::Status UploadFiles(CommandContext& ctx, const UploadFlags& flags) {
  return RunUpload(ctx, flags);
}

}  // namespace calib::calibctl
