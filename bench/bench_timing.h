// Timing helpers the benchmarks share: wall and CPU clocks, and the FK floor
// (one mj_kinematics on the composed hand), which every solver bench prints
// beside its figures because the machine is shared: ratios to it travel,
// seconds do not.
//
// Example:
//   const double fk_s = calib::bench::MeasureFkFloorSeconds(hand);  // prints it
//   const auto t0 = std::chrono::steady_clock::now();
//   ... ; double wall_s = calib::bench::Seconds(t0);
#ifndef CALIB_BENCH_BENCH_TIMING_H_
#define CALIB_BENCH_BENCH_TIMING_H_

#include <sys/resource.h>

#include <Eigen/Core>
#include <chrono>
#include <cstdio>

#include "calib/compose.h"

namespace calib::bench {

// CPU seconds of the whole process (every thread), user + system.
inline double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

inline double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Seconds per mj_kinematics (via SetPose) on `hand`, over 200000 calls;
// prints the figure.
inline double MeasureFkFloorSeconds(const ComposedModel& hand) {
  auto data = hand.model.MakeData();
  Eigen::VectorXd q = Eigen::VectorXd::Zero(hand.num_sensors());
  constexpr int kCalls = 200000;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < kCalls; ++i) {
    q[i % q.size()] = 1e-6 * (i % 7);
    hand.SetPose(q, data->get());
  }
  const double fk_s = Seconds(t0) / kCalls;
  std::printf("FK floor: mj_kinematics (via SetPose) on the composed hand (%d bodies): %.2f us\n",
              hand.model.num_bodies(), 1e6 * fk_s);
  return fk_s;
}

}  // namespace calib::bench

#endif  // CALIB_BENCH_BENCH_TIMING_H_
