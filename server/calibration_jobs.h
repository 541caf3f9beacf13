// CalibrationJobs: the worker pool that runs queued calibrations.
//
// Contract:
//  - At most `workers` jobs run at once. Each worker holds one of `workers`
//    thread slots (calib/thread_budget.h) while it runs a job or task, and a
//    job's parallel passes lease the slots idle workers leave free: a job
//    alone uses every core, two share them, and calibration never runs more
//    threads than the budget the server was given (core_budget.h; BLAS is
//    pinned to one thread), whatever is queued.
//  - Jobs live in SQLite (storage/database.h): a worker claims a QUEUED row
//    (-> RUNNING), reports progress to it (throttled), and finishes it. After
//    a crash, Start() re-queues every RUNNING row, so an interrupted job runs
//    again from the start and a queued one is never lost; a job interrupted
//    max_attempts times ends FAILED ("interrupted N times; last stage S")
//    instead, so a job that crashes the process cannot crash-loop it.
//  - Fairness: the next job is the oldest queued one of the robot with the
//    fewest running jobs, ties going to the robot served least recently, so
//    one lab's burst does not starve another robot.
//  - Cancel: a QUEUED job is cancelled by storage at once; a RUNNING one is
//    flagged, and its engine run stops at its next progress report (the
//    engine reports at least every ~2000 frames: well under a second).
//    Deleting the robot stops its running jobs the same way (CancelRobot, or
//    the progress write finding the row gone).
//  - Shutdown() interrupts running jobs without finishing them: their rows
//    go back to QUEUED with the attempt given back (a planned restart does
//    not count towards max_attempts), to run again at the next Start().
//  - A failing job never takes the server down: every engine error becomes
//    FAILED with the engine's code and message.
//  - Short engine tasks (RunTask: Validate's loop tests, Export's model
//    compile) run on the same workers, so no RPC thread does engine work and
//    the budget holds for them too. A worker takes a waiting task before the
//    next calibration (a task is ~1 s, a job minutes), but never interrupts a
//    running job: with every worker busy, a task waits for the first job to
//    end, or until its caller's deadline. At most max_waiting_tasks wait;
//    beyond that RunTask is RESOURCE_EXHAUSTED at once.
//
// Example:
//   CalibrationJobs jobs(db, {.workers = budget.cores(), .models_dir = "models"});
//   if (absl::Status s = jobs.Start(); !s.ok()) return s;
//   ... jobs.Wake();  // after CreateCalibration
//   jobs.Shutdown();
#ifndef CALIB_SERVER_CALIBRATION_JOBS_H_
#define CALIB_SERVER_CALIBRATION_JOBS_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "calib/thread_budget.h"
#include "storage/database.h"

namespace calib::server {

namespace internal {

// The fairness rule (see above), as a pure function for tests: the index in
// `queued` (oldest first) of the job to run next, skipping `claimed` keys
// ("robot/id"), or -1. running_per_robot and last_served (a sequence number
// of the robot's last start) default to 0 for robots absent from them.
int PickFair(const std::vector<storage::CalibrationRow>& queued,
             const absl::flat_hash_map<std::string, int>& running_per_robot,
             const absl::flat_hash_map<std::string, uint64_t>& last_served,
             const absl::flat_hash_map<std::string, bool>& claimed);

}  // namespace internal

struct JobsOptions {
  // Worker threads (>= 1): the core budget.
  int workers = 1;
  std::string models_dir = "models";
  // Start() fails, instead of re-queuing, a RUNNING job already started this
  // many times (>= 1): each start ended with the process dying under it, so
  // running it again would likely take the server down again.
  int max_attempts = 3;
  // Least time between two progress writes of one job (the stage changing
  // always writes).
  absl::Duration progress_interval = absl::Milliseconds(250);
  // Workers also look for queued jobs this often without being woken (a job
  // queued by another process sharing the file, or re-queued at start).
  absl::Duration poll_interval = absl::Seconds(2);
  // Engine tasks (RunTask) allowed to wait for a worker (>= 1); each waiting
  // one holds its caller's RPC thread, so this also bounds those.
  int max_waiting_tasks = 16;
  // If set, runs first on each worker thread (calibd lowers their priority
  // there: thread_priority.h; the engine's parallel threads inherit it).
  std::function<void()> worker_thread_start = nullptr;

  absl::Status Validate() const;
};

class CalibrationJobs {
 public:
  CalibrationJobs(storage::Database* db, JobsOptions options);
  ~CalibrationJobs();
  CalibrationJobs(const CalibrationJobs&) = delete;
  CalibrationJobs& operator=(const CalibrationJobs&) = delete;

  // Re-queues interrupted jobs and starts the workers.
  absl::Status Start();
  // Stops the workers, interrupting running jobs (re-queued in storage).
  void Shutdown();

  // A job was queued: wake a worker.
  void Wake();
  // Flags a running job for cancellation (storage has recorded the request).
  void Cancel(const std::string& robot_id, const std::string& id);
  // The robot was deleted (its rows are gone): flags every running job of it,
  // which stops at its next progress report instead of running to the end.
  void CancelRobot(const std::string& robot_id);

  // Change notification for Watch: a counter that grows whenever any job's
  // stored state or progress changes (the stream supervisor's ticks read it).
  uint64_t version() const;

  int running_jobs() const;

  // Runs `task` on a worker (see the contract above) and returns once it has
  // run. Without running it: RESOURCE_EXHAUSTED when max_waiting_tasks are
  // already waiting; DEADLINE_EXCEEDED when `deadline` passes, or CANCELLED
  // when `abandoned` (polled, may be empty) returns true, before a worker
  // took it; UNAVAILABLE when the pool is shutting down. Once a worker has
  // taken it the call waits for it to end, so `task` may refer to the
  // caller's locals. `what` names the task in those errors.
  absl::Status RunTask(const std::string& what, std::function<void()> task, absl::Time deadline,
                       std::function<bool()> abandoned = nullptr);

 private:
  struct Task {
    std::function<void()> fn;
    bool started = false;  // guarded by mu_
    bool done = false;     // guarded by mu_
  };
  // Runs waiting tasks until none is left; false if stopping.
  bool RunWaitingTasks();
  struct Running {
    std::string robot_id;
    std::atomic<bool> cancel{false};
  };
  void WorkerLoop();
  // The next queued job to run, claimed in memory; nullopt when none.
  std::optional<storage::CalibrationRow> PickNext();
  void RunOne(const storage::CalibrationRow& row);
  void Bump();

  storage::Database* db_;
  JobsOptions options_;
  mutable absl::Mutex mu_;
  mutable absl::CondVar wake_;     // workers wait here
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t version_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t wake_count_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t served_ ABSL_GUARDED_BY(mu_) = 0;
  // Running jobs by "robot/id"; robots' running counts and last service.
  absl::flat_hash_map<std::string, std::shared_ptr<Running>> running_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, int> running_per_robot_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, uint64_t> last_served_ ABSL_GUARDED_BY(mu_);
  std::deque<std::shared_ptr<Task>> tasks_ ABSL_GUARDED_BY(mu_);
  mutable absl::CondVar task_done_;  // RunTask callers wait here
  std::vector<std::thread> workers_;
  // `workers` slots: a worker holds one while it runs a job or task, and the
  // engine's parallel passes lease the idle workers' (made in Start).
  std::unique_ptr<ThreadBudget> threads_;
};

}  // namespace calib::server

#endif  // CALIB_SERVER_CALIBRATION_JOBS_H_
