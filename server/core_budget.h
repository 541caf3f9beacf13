// The process-wide CPU core budget.
//
// Read once at start-up and passed to every pool (gRPC, job workers, Ceres,
// BLAS): no other code asks the machine how many cores it has. The budget is
// the smallest of the operator's request (--cores), the CPU quota of the
// container the process runs in (cgroup v2 cpu.max or v1 cfs_quota/period,
// rounded up) and the CPUs the scheduler lets the process use.
// std::thread::hardware_concurrency() ignores container quotas, so it is not
// used (docs/packages.md).
//
// Example:
//   absl::StatusOr<CoreBudget> budget = CoreBudget::Detect(/*requested_cores=*/2);
//   grpc_threads = budget->cores() * kGrpcThreadsPerCore;
#ifndef CALIB_SERVER_CORE_BUDGET_H_
#define CALIB_SERVER_CORE_BUDGET_H_

#include <optional>
#include <string>

#include "absl/status/statusor.h"

namespace calib::server {

class CoreBudget {
 public:
  // INVALID_ARGUMENT when requested_cores < 1. `cgroup_root` is for tests.
  static absl::StatusOr<CoreBudget> Detect(int requested_cores,
                                           const std::string& cgroup_root = "/sys/fs/cgroup");

  // Cores granted, >= 1.
  int cores() const { return cores_; }
  // Human-readable account of how the budget was chosen, for the start-up log.
  const std::string& explanation() const { return explanation_; }

  // Pins BLAS/OpenMP pools to ONE thread each by environment, before any
  // library reads it: the budget is spent as cores() calibration worker
  // slots (calibration_jobs.h, calib/thread_budget.h) which the engine's own
  // parallel passes lease, so a BLAS pool per thread would multiply it. Call
  // once, before threads start.
  void ApplyToEnvironment() const;

 private:
  CoreBudget(int cores, std::string explanation)
      : cores_(cores), explanation_(std::move(explanation)) {}
  int cores_;
  std::string explanation_;
};

namespace internal {
// The quota in cores (rounded up), or nullopt when there is none. Reads
// <root>/cpu.max (v2) or <root>/cpu/cpu.cfs_quota_us + cpu.cfs_period_us (v1).
std::optional<int> ReadCgroupQuotaCores(const std::string& cgroup_root);
}  // namespace internal

}  // namespace calib::server

#endif  // CALIB_SERVER_CORE_BUDGET_H_
