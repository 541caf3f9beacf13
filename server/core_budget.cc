#include "server/core_budget.h"

#include <sched.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace calib::server {
namespace internal {
namespace {

std::optional<std::string> ReadFirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) return std::nullopt;
  return line;
}

std::optional<int> CoresFromQuota(double quota_us, double period_us) {
  if (quota_us <= 0 || period_us <= 0) return std::nullopt;
  return std::max(1, static_cast<int>(std::ceil(quota_us / period_us - 1e-9)));
}

}  // namespace

std::optional<int> ReadCgroupQuotaCores(const std::string& cgroup_root) {
  // cgroup v2: "max 100000" (no quota) or "200000 100000".
  if (auto line = ReadFirstLine(cgroup_root + "/cpu.max")) {
    std::istringstream fields(*line);
    std::string quota;
    double period = 0;
    fields >> quota >> period;
    if (quota == "max") return std::nullopt;
    return CoresFromQuota(std::atof(quota.c_str()), period);
  }
  // cgroup v1: quota -1 means unlimited.
  auto quota = ReadFirstLine(cgroup_root + "/cpu/cpu.cfs_quota_us");
  auto period = ReadFirstLine(cgroup_root + "/cpu/cpu.cfs_period_us");
  if (quota && period) return CoresFromQuota(std::atof(quota->c_str()), std::atof(period->c_str()));
  return std::nullopt;
}

}  // namespace internal

absl::StatusOr<CoreBudget> CoreBudget::Detect(int requested_cores, const std::string& cgroup_root) {
  if (requested_cores < 1) {
    return absl::InvalidArgumentError(absl::StrCat("cores is ", requested_cores, "; must be >= 1"));
  }
  int cores = requested_cores;
  std::string why = absl::StrCat("requested ", requested_cores);

  // The container's CPU quota caps the budget: running more threads than it
  // only adds throttling.
  if (std::optional<int> quota = internal::ReadCgroupQuotaCores(cgroup_root)) {
    absl::StrAppend(&why, ", cgroup quota ", *quota);
    cores = std::min(cores, *quota);
  } else {
    absl::StrAppend(&why, ", no cgroup quota");
  }
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    int allowed = CPU_COUNT(&set);
    absl::StrAppend(&why, ", ", allowed, " CPUs in affinity mask");
    if (allowed > 0) cores = std::min(cores, allowed);
  }
  absl::StrAppend(&why, " -> ", cores, " cores");
  return CoreBudget(cores, why);
}

void CoreBudget::ApplyToEnvironment() const {
  const std::string n = "1";
  for (const char* var : {"OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"}) {
    setenv(var, n.c_str(), /*overwrite=*/1);
  }
}

}  // namespace calib::server
