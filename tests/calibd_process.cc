#include "tests/calibd_process.h"

#include <signal.h>
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace calib::testing {
namespace {

std::string CalibdBinary() {
  const char* path = std::getenv("CALIBD");
  if (path == nullptr) {
    std::fprintf(stderr, "CALIBD is not set: run this test through ctest\n");
    std::abort();
  }
  return path;
}

[[noreturn]] void Die(const std::string& why) {
  std::fprintf(stderr, "CalibdProcess: %s\n", why.c_str());
  std::abort();
}

}  // namespace

std::string TempDir(const std::string& tag) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = absl::StrCat("calib_", tag, "_", info ? info->name() : "x", "_", getpid());
  std::filesystem::path dir = std::filesystem::temp_directory_path() / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

CalibdProcess CalibdProcess::StartOrDie(const std::string& dir,
                                        const std::vector<std::string>& extra_flags) {
  CalibdProcess p;
  p.dir_ = dir;
  p.db_path_ = dir + "/calib.db";
  int ready[2];
  if (pipe(ready) != 0) Die("pipe failed");

  std::vector<std::string> args = {CalibdBinary(), "--db", p.db_path_, "--listen",
                                   "127.0.0.1:0", "--ready-fd", std::to_string(ready[1]),
                                   "--shutdown-grace-s", "5"};
  if (const char* models = std::getenv("CALIB_MODELS_DIR")) {
    args.insert(args.end(), {"--models-dir", models});
  }
  args.insert(args.end(), extra_flags.begin(), extra_flags.end());
  std::string log_path = dir + "/calibd.log";

  // Everything the child needs is prepared before fork(): the test process
  // has gRPC threads, so the child may only make async-signal-safe calls.
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int log_fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  p.pid_ = fork();
  if (p.pid_ < 0) Die("fork failed");
  if (p.pid_ == 0) {
    close(ready[0]);
    if (log_fd >= 0) dup2(log_fd, STDERR_FILENO);
    execv(argv[0], argv.data());
    _exit(127);
  }
  if (log_fd >= 0) close(log_fd);
  close(ready[1]);

  // calibd writes its port to the pipe once serving; EOF first means it died.
  std::string port_text;
  char buffer[32];
  ssize_t n;
  while ((n = read(ready[0], buffer, sizeof(buffer))) > 0) port_text.append(buffer, n);
  close(ready[0]);
  p.port_ = std::atoi(port_text.c_str());
  if (p.port_ <= 0) {
    std::ifstream log(log_path);
    std::string text((std::istreambuf_iterator<char>(log)), {});
    Die("calibd did not start; its log:\n" + text);
  }
  std::ifstream token_file(p.db_path_ + ".admin-token");
  std::getline(token_file, p.admin_token_);
  p.channel_ = grpc::CreateChannel(absl::StrCat("127.0.0.1:", p.port_),
                                   grpc::InsecureChannelCredentials());
  return p;
}

CalibdProcess::CalibdProcess(CalibdProcess&& other) noexcept { *this = std::move(other); }

CalibdProcess& CalibdProcess::operator=(CalibdProcess&& other) noexcept {
  dir_ = std::move(other.dir_);
  db_path_ = std::move(other.db_path_);
  admin_token_ = std::move(other.admin_token_);
  port_ = other.port_;
  pid_ = other.pid_;
  channel_ = std::move(other.channel_);
  other.pid_ = -1;
  return *this;
}

CalibdProcess::~CalibdProcess() {
  if (pid_ > 0) Kill();
}

int CalibdProcess::Terminate() {
  int status = 0;
  if (pid_ <= 0) return -1;
  kill(pid_, SIGTERM);
  waitpid(pid_, &status, 0);
  pid_ = -1;
  return status;
}

void CalibdProcess::Kill() {
  if (pid_ <= 0) return;
  kill(pid_, SIGKILL);
  waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

std::unique_ptr<v1::CalibService::Stub> CalibdProcess::Stub() const {
  return v1::CalibService::NewStub(channel_);
}

void CalibdProcess::Authorize(grpc::ClientContext& context) const {
  AuthorizeWith(context, admin_token_);
}

void CalibdProcess::AuthorizeWith(grpc::ClientContext& context, const std::string& token) {
  context.AddMetadata("authorization", "Bearer " + token);
}

std::string CalibdProcess::CreateToken(const std::string& role, const std::string& robot) const {
  std::vector<std::string> argv = {CalibdBinary(), "token", "create", "--db", db_path_, "--role",
                                   role};
  if (!robot.empty()) argv.insert(argv.end(), {"--robot", robot});
  std::string out;
  if (RunCommand(argv, &out) != 0) Die("calibd token create failed");
  return std::string(absl::StripTrailingAsciiWhitespace(out));
}

v1::UploadStatus GetUploadStatus(v1::CalibService::Stub& stub, const std::string& token,
                                 const std::string& session) {
  grpc::ClientContext context;
  CalibdProcess::AuthorizeWith(context, token);
  v1::GetUploadStatusRequest request;
  request.set_session(session);
  v1::UploadStatus status;
  const grpc::Status s = stub.GetUploadStatus(&context, request, &status);
  EXPECT_TRUE(s.ok()) << session << ": " << s.error_message();
  return status;
}

std::vector<v1::SampleBatch> ReadAllBatches(v1::CalibService::Stub& stub, const std::string& token,
                                            const std::string& session, grpc::Status* status) {
  grpc::ClientContext context;
  CalibdProcess::AuthorizeWith(context, token);
  v1::ReadSamplesRequest request;
  request.set_session(session);
  auto reader = stub.ReadSamples(&context, request);
  std::vector<v1::SampleBatch> batches;
  v1::SampleBatch batch;
  while (reader->Read(&batch)) batches.push_back(batch);
  const grpc::Status s = reader->Finish();
  if (status != nullptr) {
    *status = s;
  } else {
    EXPECT_TRUE(s.ok()) << session << ": " << s.error_message();
  }
  return batches;
}

UploadOutcome UploadBatches(v1::CalibService::Stub& stub, const std::string& token,
                            const std::string& session,
                            const std::vector<v1::SampleBatch>& batches, int stop_after_acks) {
  UploadOutcome outcome;
  grpc::ClientContext context;
  CalibdProcess::AuthorizeWith(context, token);
  auto stream = stub.UploadSamples(&context);
  // Acks are read on a second thread while batches go out, as a real client
  // would; gRPC allows one reader and one writer at a time.
  std::thread reader([&] {
    v1::UploadSamplesResponse ack;
    while (stream->Read(&ack)) {
      outcome.acks.push_back(ack);
      if (stop_after_acks > 0 && static_cast<int>(outcome.acks.size()) >= stop_after_acks) {
        context.TryCancel();
        return;
      }
    }
  });
  for (size_t i = 0; i < batches.size(); ++i) {
    v1::UploadSamplesRequest request;
    if (i == 0) request.set_session(session);
    *request.mutable_batch() = batches[i];
    if (!stream->Write(request)) break;
  }
  stream->WritesDone();
  reader.join();
  outcome.status = stream->Finish();
  return outcome;
}

int RunCommand(const std::vector<std::string>& argv, std::string* out) {
  int pipe_fds[2];
  if (pipe(pipe_fds) != 0) return -1;
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = fork();
  if (pid == 0) {
    dup2(pipe_fds[1], STDOUT_FILENO);
    close(pipe_fds[0]);
    close(pipe_fds[1]);
    execvp(args[0], args.data());
    _exit(127);
  }
  close(pipe_fds[1]);
  std::string text;
  char buffer[4096];
  ssize_t n;
  while ((n = read(pipe_fds[0], buffer, sizeof(buffer))) > 0) text.append(buffer, n);
  close(pipe_fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  if (out) *out = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace calib::testing
