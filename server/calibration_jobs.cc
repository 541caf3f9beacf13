#include "server/calibration_jobs.h"

#include <algorithm>
#include <limits>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/calibration_runner.h"
#include "server/log.h"

namespace calib::server {
namespace {

std::string Key(const std::string& robot_id, const std::string& id) {
  return absl::StrCat(robot_id, "/", id);
}

}  // namespace

namespace internal {

int PickFair(const std::vector<storage::CalibrationRow>& queued,
             const absl::flat_hash_map<std::string, int>& running_per_robot,
             const absl::flat_hash_map<std::string, uint64_t>& last_served,
             const absl::flat_hash_map<std::string, bool>& claimed) {
  auto rank = [&](const storage::CalibrationRow& r) {
    const auto running = running_per_robot.find(r.robot_id);
    const auto served = last_served.find(r.robot_id);
    return std::make_pair(running == running_per_robot.end() ? 0 : running->second,
                          served == last_served.end() ? uint64_t{0} : served->second);
  };
  int best = -1;
  for (int i = 0; i < static_cast<int>(queued.size()); ++i) {
    if (claimed.contains(Key(queued[i].robot_id, queued[i].id))) continue;
    // Rows come oldest first, so a strict comparison keeps a robot's oldest.
    if (best < 0 || rank(queued[i]) < rank(queued[best])) best = i;
  }
  return best;
}

}  // namespace internal

absl::Status JobsOptions::Validate() const {
  if (workers < 1) {
    return absl::InvalidArgumentError(absl::StrFormat("workers = %d: must be >= 1", workers));
  }
  if (models_dir.empty()) return absl::InvalidArgumentError("models_dir is empty");
  if (max_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_attempts = %d: must be >= 1", max_attempts));
  }
  if (progress_interval < absl::ZeroDuration() || poll_interval <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("progress_interval must be >= 0 and poll_interval > 0");
  }
  if (max_waiting_tasks < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("max_waiting_tasks = %d: must be >= 1", max_waiting_tasks));
  }
  return absl::OkStatus();
}

CalibrationJobs::CalibrationJobs(storage::Database* db, JobsOptions options)
    : db_(db), options_(std::move(options)) {}

CalibrationJobs::~CalibrationJobs() { Shutdown(); }

absl::Status CalibrationJobs::Start() {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  absl::StatusOr<storage::RecoveredCalibrations> recovered =
      db_->RequeueInterruptedCalibrations(options_.max_attempts).get();
  if (!recovered.ok()) return recovered.status();
  if (recovered->requeued > 0) {
    CALIB_LOG("re-queued %d calibration(s) interrupted by a restart", recovered->requeued);
  }
  if (recovered->failed > 0) {
    CALIB_LOG("failed %d calibration(s) interrupted %d times (--max-job-attempts)",
              recovered->failed, options_.max_attempts);
  }
  if (threads_ == nullptr) threads_ = std::make_unique<ThreadBudget>(options_.workers);
  for (int i = 0; i < options_.workers; ++i) {
    workers_.emplace_back([this] {
      if (options_.worker_thread_start) options_.worker_thread_start();
      WorkerLoop();
    });
  }
  return absl::OkStatus();
}

void CalibrationJobs::Shutdown() {
  {
    absl::MutexLock lock(&mu_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
    // Interrupt running jobs: their workers put them back to QUEUED (their
    // attempt given back), to run again after the next Start().
    for (auto& [key, job] : running_) job->cancel.store(true);
    wake_.SignalAll();
    task_done_.SignalAll();
  }
  for (std::thread& t : workers_) t.join();
  workers_.clear();
}

void CalibrationJobs::Wake() {
  absl::MutexLock lock(&mu_);
  ++wake_count_;
  wake_.Signal();
}

void CalibrationJobs::Cancel(const std::string& robot_id, const std::string& id) {
  absl::MutexLock lock(&mu_);
  auto it = running_.find(Key(robot_id, id));
  if (it != running_.end()) it->second->cancel.store(true);
  ++version_;
}

void CalibrationJobs::CancelRobot(const std::string& robot_id) {
  absl::MutexLock lock(&mu_);
  for (auto& [key, job] : running_) {
    if (job->robot_id == robot_id) job->cancel.store(true);
  }
  ++version_;
}

void CalibrationJobs::Bump() {
  absl::MutexLock lock(&mu_);
  ++version_;
}

uint64_t CalibrationJobs::version() const {
  absl::MutexLock lock(&mu_);
  return version_;
}

int CalibrationJobs::running_jobs() const {
  absl::MutexLock lock(&mu_);
  return static_cast<int>(running_.size());
}

absl::Status CalibrationJobs::RunTask(const std::string& what, std::function<void()> task,
                                      absl::Time deadline, std::function<bool()> abandoned) {
  auto entry = std::make_shared<Task>();
  entry->fn = std::move(task);
  absl::MutexLock lock(&mu_);
  if (stopping_ || workers_.empty()) {
    return absl::UnavailableError(absl::StrCat(what, ": the server is shutting down"));
  }
  if (static_cast<int>(tasks_.size()) >= options_.max_waiting_tasks) {
    return absl::ResourceExhaustedError(
        absl::StrFormat("%s: %d engine tasks already wait for a worker; retry later", what,
                        options_.max_waiting_tasks));
  }
  tasks_.push_back(entry);
  ++wake_count_;
  wake_.Signal();
  // Poll `abandoned` (a client gone) at this period while waiting.
  constexpr absl::Duration kAbandonPoll = absl::Milliseconds(200);
  while (!entry->done) {
    if (!entry->started) {
      absl::Status gone;
      if (stopping_) {
        gone = absl::UnavailableError(absl::StrCat(what, ": the server is shutting down"));
      } else if (absl::Now() >= deadline) {
        gone = absl::DeadlineExceededError(absl::StrCat(
            what, ": deadline passed while waiting for a calibration worker (all busy)"));
      } else if (abandoned && abandoned()) {
        gone = absl::CancelledError(absl::StrCat(what, ": cancelled by the client"));
      }
      if (!gone.ok()) {
        tasks_.erase(std::find(tasks_.begin(), tasks_.end(), entry));
        return gone;
      }
    }
    task_done_.WaitWithDeadline(&mu_, std::min(deadline, absl::Now() + kAbandonPoll));
  }
  return absl::OkStatus();
}

bool CalibrationJobs::RunWaitingTasks() {
  while (true) {
    std::shared_ptr<Task> task;
    {
      absl::MutexLock lock(&mu_);
      if (stopping_) return false;
      if (tasks_.empty()) return true;
      task = tasks_.front();
      tasks_.pop_front();
      task->started = true;
    }
    {
      ThreadBudget::Lease slot = threads_->Acquire();
      task->fn();
    }
    absl::MutexLock lock(&mu_);
    task->done = true;
    task_done_.SignalAll();
  }
}

std::optional<storage::CalibrationRow> CalibrationJobs::PickNext() {
  absl::StatusOr<std::vector<storage::CalibrationRow>> queued =
      db_->ListCalibrationsInState(storage::CalibrationState::kQueued);
  if (!queued.ok()) {
    CALIB_LOG("calibration queue unreadable: %s", queued.status().ToString());
    return std::nullopt;
  }
  absl::MutexLock lock(&mu_);
  absl::flat_hash_map<std::string, bool> claimed;
  for (const auto& [key, job] : running_) claimed[key] = true;
  const int index = internal::PickFair(*queued, running_per_robot_, last_served_, claimed);
  if (index < 0) return std::nullopt;
  const storage::CalibrationRow* best = &(*queued)[index];
  auto job = std::make_shared<Running>();
  job->robot_id = best->robot_id;
  running_[Key(best->robot_id, best->id)] = job;
  ++running_per_robot_[best->robot_id];
  last_served_[best->robot_id] = ++served_;
  return *best;
}

void CalibrationJobs::WorkerLoop() {
  while (true) {
    // Short engine tasks first: a caller waits on each.
    if (!RunWaitingTasks()) return;
    std::optional<storage::CalibrationRow> next = PickNext();
    if (next.has_value()) {
      RunOne(*next);
      absl::MutexLock lock(&mu_);
      running_.erase(Key(next->robot_id, next->id));
      if (--running_per_robot_[next->robot_id] == 0) running_per_robot_.erase(next->robot_id);
      ++version_;
        continue;
    }
    absl::MutexLock lock(&mu_);
    const uint64_t seen = wake_count_;
    const absl::Time deadline = absl::Now() + options_.poll_interval;
    while (!stopping_ && wake_count_ == seen && tasks_.empty()) {
      if (wake_.WaitWithDeadline(&mu_, deadline)) break;
    }
  }
}

void CalibrationJobs::RunOne(const storage::CalibrationRow& queued) {
  // Claim it in storage; a cancel may have won the race.
  absl::StatusOr<storage::CalibrationRow> row =
      db_->StartCalibration(queued.robot_id, queued.id).get();
  if (!row.ok()) return;
  Bump();
  std::shared_ptr<Running> job;
  {
    absl::MutexLock lock(&mu_);
    job = running_[Key(row->robot_id, row->id)];
  }
  CALIB_LOG("calibration %s/%s started (attempt %d)", row->robot_id, row->id, row->attempts);

  // Progress: written through (throttled), and the cancel flag consulted.
  std::optional<pipeline::Stage> last_stage;
  absl::Time last_write = absl::InfinitePast();
  const JobProgressFn progress = [&](pipeline::Stage stage, double fraction) {
    if (job->cancel.load()) return false;
    const absl::Time now = absl::Now();
    if (stage != last_stage || now - last_write >= options_.progress_interval) {
      absl::StatusOr<bool> cancel =
          db_->UpdateCalibrationProgress(row->robot_id, row->id, stage, fraction).get();
      last_stage = stage;
      last_write = now;
      Bump();
      // NOT_FOUND: the robot (and the job with it) was deleted, here or by
      // another process sharing the file: nothing is left to run for.
      if ((cancel.ok() && *cancel) ||
          (!cancel.ok() && cancel.status().code() == absl::StatusCode::kNotFound)) {
        job->cancel.store(true);
      }
    }
    return !job->cancel.load();
  };
  // This worker's slot; blocks while a lone job's parallel pass holds it.
  ThreadBudget::Lease slot = threads_->Acquire();
  absl::StatusOr<v1::CalibrationResult> result =
      RunCalibrationJob(*db_, options_.models_dir, *row, progress, threads_.get());
  slot.Release();

  bool stopping;
  {
    absl::MutexLock lock(&mu_);
    stopping = stopping_;
  }
  absl::Status finished;
  if (result.ok()) {
    finished = db_->FinishCalibration(row->robot_id, row->id, storage::CalibrationState::kSucceeded,
                                      0, "", result->SerializeAsString(),
                                      SummarizeResult(*result).SerializeAsString())
                   .get();
    CALIB_LOG("calibration %s/%s succeeded", row->robot_id, row->id);
  } else if (result.status().code() == absl::StatusCode::kCancelled && stopping) {
    // Interrupted by a graceful shutdown: back to QUEUED with its attempt
    // given back, so planned restarts never add up to --max-job-attempts.
    // Should that write fail, the row stays RUNNING and the next start's
    // recovery re-queues it, counting the attempt.
    absl::StatusOr<storage::CalibrationRow> released =
        db_->ReleaseCalibration(row->robot_id, row->id).get();
    CALIB_LOG("calibration %s/%s interrupted by shutdown; it will run again%s", row->robot_id,
              row->id, released.ok() ? "" : absl::StrCat(" (", released.status().ToString(), ")"));
    return;
  } else if (result.status().code() == absl::StatusCode::kCancelled) {
    finished = db_->FinishCalibration(row->robot_id, row->id, storage::CalibrationState::kCancelled,
                                      0, "", "")
                   .get();
    CALIB_LOG("calibration %s/%s cancelled", row->robot_id, row->id);
  } else {
    // The stage it failed in, with the engine's cause: "in stage alignment:
    // Procrustes needs 3 weighted point pairs, got 2".
    finished =
        db_->FinishCalibration(
               row->robot_id, row->id, storage::CalibrationState::kFailed,
               static_cast<int>(result.status().code()),
               absl::StrCat("in stage ", pipeline::StageName(last_stage.value_or(row->stage)), ": ",
                            result.status().message()),
               "")
            .get();
    CALIB_LOG("calibration %s/%s failed: %s", row->robot_id, row->id, result.status().ToString());
  }
  if (!finished.ok()) {
    CALIB_LOG("calibration %s/%s: could not record its end: %s", row->robot_id, row->id,
              finished.ToString());
  }
}

}  // namespace calib::server
