#include "tests/calibctl_fixture.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iterator>

namespace calib::testing {
std::string ReadWholeFile(const std::string& path) {
  std::ifstream file(path);
  return std::string(std::istreambuf_iterator<char>(file), {});
}

CommandRun RunCaptured(std::vector<std::string> argv, std::vector<std::string> env,
                       const std::string& scratch_dir) {
  const std::string out_path = scratch_dir + "/stdout", err_path = scratch_dir + "/stderr";
  std::vector<char*> args, envp;
  for (std::string& a : argv) args.push_back(a.data());
  args.push_back(nullptr);
  for (std::string& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  // Files, not pipes: a chatty child can never block on a full pipe.
  const int out_fd = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const int err_fd = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out_fd, STDOUT_FILENO);
    dup2(err_fd, STDERR_FILENO);
    execve(args[0], args.data(), envp.data());
    _exit(127);
  }
  close(out_fd);
  close(err_fd);
  int status = 0;
  waitpid(pid, &status, 0);
  return CommandRun{WIFEXITED(status) ? WEXITSTATUS(status) : -1, ReadWholeFile(out_path),
                    ReadWholeFile(err_path)};
}

void CalibctlFixture::SetUp() {
  const char* calibctl = std::getenv("CALIBCTL");
  if (calibctl == nullptr || std::getenv("CALIBD") == nullptr) {
    GTEST_SKIP() << "needs $CALIBCTL and $CALIBD (set by ctest)";
  }
  calibctl_ = calibctl;
  dir_ = TempDir("calibctl");
  calibd_ = std::make_unique<CalibdProcess>(CalibdProcess::StartOrDie(dir_));
  server_ = "127.0.0.1:" + std::to_string(calibd_->port());
  token_file_ = calibd_->db_path() + ".admin-token";
}

CommandRun CalibctlFixture::Calibctl(std::vector<std::string> args, std::vector<std::string> env) {
  args.insert(args.begin(), calibctl_);
  env.push_back("HOME=" + dir_);
  env.push_back("PATH=/usr/bin:/bin");
  if (const char* models = std::getenv("CALIB_MODELS_DIR")) {
    env.push_back(std::string("CALIB_MODELS_DIR=") + models);
  }
  return RunCaptured(std::move(args), std::move(env), dir_);
}

CommandRun CalibctlFixture::Admin(std::vector<std::string> args) {
  args.insert(args.begin(), {"--server", server_, "--token-file", token_file_});
  return Calibctl(std::move(args));
}

}  // namespace calib::testing
