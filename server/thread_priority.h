// Background scheduling priority for calibd's bulk-work threads.
//
// calibd runs on few cores (2 on the reference machine). Its bulk work (the
// storage writer inserting and committing batches, the stream workers
// decoding uploads and reading downloads, the calibration workers) competes
// for them with gRPC's threads, which answer every call, health checks
// included. With all at the same priority a health check waits behind
// whole time slices of bulk work (ingest_bench, 100 robots: p99 62 ms, max
// 110 ms). Run the bulk threads a few nice levels lower and the scheduler
// lets a woken gRPC thread preempt them at once.
//
// Nice only weighs threads that compete for a core: on an otherwise idle
// machine a niced thread still gets a whole core, so jobs and ingest run at
// full speed when nothing else wants the CPU (thread_priority_test.cc checks
// both). Raising one's own nice value needs no privilege.
//
// Example:
//   std::thread writer([] {
//     LowerCurrentThreadPriority(kDefaultBackgroundNice);  // first thing
//     ...
//   });
#ifndef CALIB_SERVER_THREAD_PRIORITY_H_
#define CALIB_SERVER_THREAD_PRIORITY_H_

#include <functional>

#include "absl/status/status.h"

namespace calib::server {

// Nice levels calibd's bulk threads run below its gRPC threads by default
// (--background-nice). +10 gives a nice-0 thread about 9 times their CPU
// share while both are runnable (CFS weights 1024 : 110).
inline constexpr int kDefaultBackgroundNice = 10;

// Raises the calling thread's nice value by `increment` (0..19; 0 leaves it
// as is), capped at 19, the lowest priority. Only this thread changes;
// threads it starts afterwards inherit the value. Linux-only in effect
// (elsewhere a no-op returning OK).
absl::Status LowerCurrentThreadPriority(int increment);

// A thread-start hook lowering the thread's priority by `increment`, for
// the pools that take one; a failure is logged once per thread, never fatal
// (the thread then runs at normal priority).
std::function<void()> BackgroundThreadStart(int increment);

}  // namespace calib::server

#endif  // CALIB_SERVER_THREAD_PRIORITY_H_
