// Test support: a real calibd process on loopback with a real SQLite file,
// and stubs connected to it.
//
// The binary comes from $CALIBD (set by ctest). Readiness is signalled by
// calibd itself over a pipe (--ready-fd), so tests never poll or sleep.
//
// Example:
//   CalibdProcess calibd = CalibdProcess::StartOrDie(TempDir("upload"));
//   auto stub = calibd.Stub();
//   grpc::ClientContext context;
//   calibd.Authorize(context);  // admin token from <db>.admin-token
//   stub->GetRobot(&context, request, &robot);
#ifndef CALIB_TESTS_CALIBD_PROCESS_H_
#define CALIB_TESTS_CALIBD_PROCESS_H_

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "calib/v1/calib_service.grpc.pb.h"

namespace calib::testing {

// A fresh, empty directory under the system temp dir, unique per test.
std::string TempDir(const std::string& tag);

class CalibdProcess {
 public:
  // Starts calibd on 127.0.0.1:<free port> with <dir>/calib.db and waits until
  // it serves. Extra flags are appended. Aborts the test binary on failure.
  static CalibdProcess StartOrDie(const std::string& dir,
                                  const std::vector<std::string>& extra_flags = {});

  CalibdProcess(CalibdProcess&& other) noexcept;
  CalibdProcess& operator=(CalibdProcess&& other) noexcept;
  ~CalibdProcess();  // SIGKILLs a still-running server

  // SIGTERM and wait; returns the exit status (as from waitpid).
  int Terminate();
  // SIGKILL and wait: the crash case.
  void Kill();

  std::unique_ptr<v1::CalibService::Stub> Stub() const;
  std::shared_ptr<grpc::Channel> Channel() const { return channel_; }
  // Adds the admin bearer token.
  void Authorize(grpc::ClientContext& context) const;
  static void AuthorizeWith(grpc::ClientContext& context, const std::string& token);

  const std::string& admin_token() const { return admin_token_; }
  const std::string& db_path() const { return db_path_; }
  const std::string& dir() const { return dir_; }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }

  // Runs `calibd token create` on this database; returns the secret.
  std::string CreateToken(const std::string& role, const std::string& robot = "") const;

 private:
  CalibdProcess() = default;
  std::string dir_, db_path_, admin_token_;
  int port_ = 0;
  pid_t pid_ = -1;
  std::shared_ptr<grpc::Channel> channel_;
};

struct UploadOutcome {
  std::vector<v1::UploadSamplesResponse> acks;
  grpc::Status status;
};

// Streams `batches` to `session` with `token` and collects every ack and the
// final status. If `stop_after_acks` > 0, returns (cancelling the stream) once
// that many acks arrived.
UploadOutcome UploadBatches(v1::CalibService::Stub& stub, const std::string& token,
                            const std::string& session,
                            const std::vector<v1::SampleBatch>& batches, int stop_after_acks = 0);

// GetUploadStatus of `session` with `token` (the call must succeed).
v1::UploadStatus GetUploadStatus(v1::CalibService::Stub& stub, const std::string& token,
                                 const std::string& session);

// ReadSamples of `session` with `token`: every batch streamed, in order.
// The call's final status goes to `status` when given, else it must be OK.
std::vector<v1::SampleBatch> ReadAllBatches(v1::CalibService::Stub& stub, const std::string& token,
                                            const std::string& session,
                                            grpc::Status* status = nullptr);

// Runs a command, returns its exit status and captures stdout (tests only).
int RunCommand(const std::vector<std::string>& argv, std::string* out = nullptr);

}  // namespace calib::testing

#endif  // CALIB_TESTS_CALIBD_PROCESS_H_
