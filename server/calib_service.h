// calib.v1.CalibService: robots, sessions and their samples over gRPC.
//
// The service only moves data between the wire, the engine's validators and
// storage: every request is authenticated, authorised and validated before it
// touches storage, and every absl::Status is converted to a grpc::Status here
// and nowhere else. Handlers never throw.
//
// Uploads (UploadSamples) pipeline batches: each checked batch is queued to
// the storage writer at once, and acks go back in order as commits complete,
// with at most `upload_window` batches in flight per stream (backpressure).
// After BeginShutdown() a stream stops once its current batch is committed
// and answers UNAVAILABLE telling the client where to resume.
//
// Example:
//   CalibServiceImpl service(db.get(), {.models_dir = "models"});
//   builder.RegisterService(&service);
#ifndef CALIB_SERVER_CALIB_SERVICE_H_
#define CALIB_SERVER_CALIB_SERVICE_H_

#include <atomic>
#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "calib/model.h"
#include "calib/model_bundle.h"
#include "calib/v1/calib_service.grpc.pb.h"
#include "server/auth.h"
#include "server/resource_names.h"
#include "server/sample_batches.h"
#include "server/stream_supervisor.h"
#include "server/upload_workers.h"
#include "storage/database.h"

namespace calib::server {

// "calib <version>" (CMake's project version): calibd --version, and each
// calibration's provenance.
inline constexpr char kSoftwareVersion[] = "calib " CALIB_VERSION;

struct ServiceOptions {
  // Directory holding the built-in models: <models_dir>/<name>/hand.xml and
  // robot.json.
  std::string models_dir = "models";
  BatchLimits limits;
  // Size caps on an uploaded robot MJCF (calib/model.h), checked on the
  // document with its includes inlined.
  MjcfLimits mjcf_limits;
  // Size caps on an uploaded model's files (calib/model_bundle.h).
  ModelBundleLimits bundle_limits;
  // Batches queued to storage but not yet acknowledged, per upload stream.
  int upload_window = 8;
  // Bytes of uploaded batches queued to storage and not yet committed, over
  // all streams (--max-inflight-mb). Past it each upload waits for its own
  // commits before reading more (backpressure), so memory stays under about
  // this plus one batch per open upload. Two of the writer's largest
  // transactions (64 MB): one committing, the next one filling; more only
  // waits in memory (ingest_bench: 256 MB gave the same MB/s, 130 MB more RSS).
  int64_t max_inflight_bytes = int64_t{128} << 20;
  // Threads that decode, check and hash uploaded batches (upload_workers.h).
  // calibd sets it from the core budget (server.cc: up to two, which keep
  // ahead of the one storage writer they feed).
  int upload_workers = 2;
  // Threads that read and check the batches ReadSamples streams (>= 1), so
  // that downloads do their storage reads off gRPC's callback threads.
  int read_workers = 1;
  // If set, runs first on each upload and read worker thread (calibd lowers
  // their priority there: thread_priority.h).
  std::function<void()> worker_thread_start = nullptr;
  // Per-token and total stream limits, idle timeout.
  StreamLimits streams;
  // Bytes of files ImportMocap streams hold while they arrive and are
  // converted, over all imports at once (--max-import-mb); one file larger
  // than this is refused as it arrives. A 10-minute 480 Hz recording of 25
  // markers is ~115 MB of C3D; converting it takes about 3x that in memory.
  int64_t max_import_bytes = int64_t{256} << 20;

  absl::Status Validate() const;
};

class CalibrationJobs;
template <typename Message>
class SupervisedWriter;

// The streaming calls are callback (reactor) methods, so an idle stream holds
// no thread (stream_reactors.cc); the unary calls stay synchronous. Uploads
// take the raw bytes, which are decoded off gRPC's threads and stored as sent;
// ReadSamples sends the stored bytes, read off gRPC's threads.
using CalibServiceBase = v1::CalibService::WithRawCallbackMethod_UploadSamples<
    v1::CalibService::WithRawCallbackMethod_ReadSamples<
        v1::CalibService::WithCallbackMethod_WatchCalibration<
            v1::CalibService::WithCallbackMethod_ImportMocap<v1::CalibService::Service>>>>;

class CalibServiceImpl final : public CalibServiceBase {
 public:
  CalibServiceImpl(storage::Database* db, ServiceOptions options);

  // The worker pool calibrations are queued to (calibration_jobs.h); must be
  // set before serving. Not owned.
  void AttachJobs(CalibrationJobs* jobs) { jobs_ = jobs; }

  // Uploads finish their current batch and end; new uploads are refused.
  void BeginShutdown() { shutting_down_.store(true); }

  // Called with false when the server cannot take more streams and true when
  // it can again (the server flips health with it). Set before serving.
  void SetCapacityListener(std::function<void(bool can_take_work)> listener) {
    capacity_listener_ = std::move(listener);
  }
  const StreamSupervisor& streams() const { return streams_; }

  grpc::Status CreateRobot(grpc::ServerContext* context, const v1::CreateRobotRequest* request,
                           v1::Robot* response) override;
  grpc::Status GetRobot(grpc::ServerContext* context, const v1::GetRobotRequest* request,
                        v1::Robot* response) override;
  grpc::Status ListRobots(grpc::ServerContext* context, const v1::ListRobotsRequest* request,
                          v1::ListRobotsResponse* response) override;
  grpc::Status DeleteRobot(grpc::ServerContext* context, const v1::DeleteRobotRequest* request,
                           google::protobuf::Empty* response) override;

  grpc::Status CreateSession(grpc::ServerContext* context, const v1::CreateSessionRequest* request,
                             v1::Session* response) override;
  grpc::Status GetSession(grpc::ServerContext* context, const v1::GetSessionRequest* request,
                          v1::Session* response) override;
  grpc::Status ListSessions(grpc::ServerContext* context, const v1::ListSessionsRequest* request,
                            v1::ListSessionsResponse* response) override;
  grpc::Status SealSession(grpc::ServerContext* context, const v1::SealSessionRequest* request,
                           v1::Session* response) override;
  grpc::Status DeleteSession(grpc::ServerContext* context, const v1::DeleteSessionRequest* request,
                             google::protobuf::Empty* response) override;

  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* UploadSamples(
      grpc::CallbackServerContext* context) override;
  grpc::Status GetUploadStatus(grpc::ServerContext* context,
                               const v1::GetUploadStatusRequest* request,
                               v1::UploadStatus* response) override;
  grpc::ServerWriteReactor<grpc::ByteBuffer>* ReadSamples(
      grpc::CallbackServerContext* context, const grpc::ByteBuffer* request) override;

  // Calibrations (calibration_handlers.cc).
  grpc::Status CreateCalibration(grpc::ServerContext* context,
                                 const v1::CreateCalibrationRequest* request,
                                 v1::Calibration* response) override;
  grpc::Status GetCalibration(grpc::ServerContext* context,
                              const v1::GetCalibrationRequest* request,
                              v1::Calibration* response) override;
  grpc::Status ListCalibrations(grpc::ServerContext* context,
                                const v1::ListCalibrationsRequest* request,
                                v1::ListCalibrationsResponse* response) override;
  grpc::Status CancelCalibration(grpc::ServerContext* context,
                                 const v1::CancelCalibrationRequest* request,
                                 v1::Calibration* response) override;
  grpc::ServerWriteReactor<v1::Calibration>* WatchCalibration(
      grpc::CallbackServerContext* context, const v1::WatchCalibrationRequest* request) override;
  grpc::Status GetCalibrationResult(grpc::ServerContext* context,
                                    const v1::GetCalibrationResultRequest* request,
                                    v1::CalibrationResult* response) override;
  grpc::Status ValidateCalibration(grpc::ServerContext* context,
                                   const v1::ValidateCalibrationRequest* request,
                                   v1::LoopTestResult* response) override;
  grpc::Status ExportCalibration(grpc::ServerContext* context,
                                 const v1::ExportCalibrationRequest* request,
                                 v1::ExportCalibrationResponse* response) override;

  grpc::Status CompareCalibrations(grpc::ServerContext* context,
                                   const v1::CompareCalibrationsRequest* request,
                                   v1::CompareCalibrationsResponse* response) override;

  // The active calibration (active_calibration_handlers.cc).
  grpc::Status SetActiveCalibration(grpc::ServerContext* context,
                                    const v1::SetActiveCalibrationRequest* request,
                                    v1::ActiveCalibrationChange* response) override;
  grpc::Status ListActiveCalibrationChanges(
      grpc::ServerContext* context, const v1::ListActiveCalibrationChangesRequest* request,
      v1::ListActiveCalibrationChangesResponse* response) override;

  // The lab's files (import_mocap_reactor.cc, import_handlers.cc).
  grpc::ServerReadReactor<v1::ImportMocapRequest>* ImportMocap(
      grpc::CallbackServerContext* context, v1::ImportMocapResponse* response) override;
  grpc::Status ImportManualCalibration(grpc::ServerContext* context,
                                       const v1::ImportManualCalibrationRequest* request,
                                       v1::ImportManualCalibrationResponse* response) override;

 private:
  absl::StatusOr<v1::ImportManualCalibrationResponse> DoImportManualCalibration(
      const grpc::ServerContext* context, const v1::ImportManualCalibrationRequest& r) const;
  // One side of CompareCalibrations (compare_handler.cc): a stored result,
  // or the robot's manual tables for ".../manual", with its resolved name.
  struct NamedResult {
    std::string name;
    v1::CalibrationResult result;
  };
  absl::StatusOr<NamedResult> LoadComparable(const grpc::ServerContext* context,
                                             const std::string& name, const char* field) const;
  // Replaces the id "active" in `name` by the robot's active calibration;
  // FAILED_PRECONDITION when it has none. Other ids are left alone.
  absl::Status ResolveActive(CalibrationName& name) const;
  absl::StatusOr<v1::ActiveCalibrationChange> DoSetActiveCalibration(
      const grpc::ServerContext* context, const v1::SetActiveCalibrationRequest& r);
  // The config a built-in model ships with (models/<name>/robot.json).
  absl::StatusOr<v1::RobotConfig> BuiltinConfig(const std::string& model_name) const;
  // The absl-status bodies of the calibration handlers.
  absl::StatusOr<v1::Calibration> DoCreateCalibration(const grpc::ServerContext* context,
                                                      const v1::CreateCalibrationRequest& r);
  absl::StatusOr<v1::Calibration> ToCalibration(const storage::CalibrationRow& row) const;
  // The stored result of a SUCCEEDED calibration.
  absl::StatusOr<v1::CalibrationResult> LoadResult(const std::string& robot_id,
                                                   const std::string& id) const;
  absl::StatusOr<v1::LoopTestResult> DoValidate(const grpc::ServerContext* context,
                                                const v1::ValidateCalibrationRequest& r) const;
  absl::StatusOr<v1::ExportCalibrationResponse> DoExport(
      const grpc::ServerContext* context, const v1::ExportCalibrationRequest& r) const;

  // The absl-status bodies of the handlers above.
  absl::StatusOr<v1::Robot> DoCreateRobot(const Principal& who, const v1::CreateRobotRequest& r);
  absl::StatusOr<v1::Session> DoCreateSession(const Principal& who,
                                              const v1::CreateSessionRequest& r);
  absl::StatusOr<Principal> Authenticate(const grpc::ServerContextBase* context) const;
  // A new stream: authenticates the caller and admits `stream` to the
  // supervisor (UNAVAILABLE once shutting down; RESOURCE_EXHAUSTED past the
  // stream limits). On success the stream must be released in OnDone.
  absl::StatusOr<Principal> AdmitStream(const grpc::ServerContextBase* context,
                                        SupervisedStream* stream);
  // Authenticates the caller, parses the robot or session name in request
  // field `field` and authorises `action` on it: the preamble of most calls.
  // `who`, when given, receives the authenticated caller.
  absl::StatusOr<std::string> AuthorizeRobot(const grpc::ServerContextBase* context,
                                             const std::string& name, const char* field,
                                             Action action) const;
  absl::StatusOr<SessionName> AuthorizeSession(const grpc::ServerContextBase* context,
                                               const std::string& name, const char* field,
                                               Action action, Principal* who = nullptr) const;
  absl::StatusOr<CalibrationName> AuthorizeCalibration(const grpc::ServerContextBase* context,
                                                       const std::string& name, const char* field,
                                                       Action action,
                                                       Principal* who = nullptr) const;
  // The stored robot, with its output-only fields filled in.
  absl::StatusOr<v1::Robot> LoadRobot(const std::string& robot_id) const;
  absl::StatusOr<v1::Session> ToSession(const storage::SessionRow& row,
                                        const v1::RobotConfig& config) const;
  // Resolves a robot's model and default config (built-in or uploaded MJCF
  // with its files), validates the config against the compiled model and
  // returns the model's bundle (the snapshot to store). Fills in
  // model_summary and model_snapshot, and clears mjcf_files (their content
  // is in the snapshot).
  absl::StatusOr<ModelBundle> ResolveAndValidateModel(v1::Robot& robot) const;

  storage::Database* db_;
  ServiceOptions options_;
  Authenticator auth_;
  std::atomic<bool> shutting_down_{false};
  CalibrationJobs* jobs_ = nullptr;
  std::function<void(bool)> capacity_listener_;
  std::atomic<int64_t> inflight_bytes_{0};  // see ServiceOptions::max_inflight_bytes
  std::atomic<int64_t> import_bytes_{0};    // see ServiceOptions::max_import_bytes
  // Idle once gRPC is shut down: no reactor outlives its task.
  UploadWorkers upload_workers_;
  UploadWorkers read_workers_;  // ReadSamples' storage reads and checks
  StreamSupervisor streams_;      // after everything its reactors use

  // The streaming calls (stream_reactors.cc).
  friend class UploadReactor;
  friend class ImportMocapReactor;
  template <typename Message>
  friend class SupervisedWriter;
  friend class ReadSamplesReactor;
  friend class WatchReactor;
};

}  // namespace calib::server

#endif  // CALIB_SERVER_CALIB_SERVICE_H_
