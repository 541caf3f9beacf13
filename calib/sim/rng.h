// Deterministic random streams for the session simulator.
//
// Purpose: every random choice the simulator makes comes from its own named
// stream, derived from the session seed and a stable name (and an index), so
// changing one knob (say the ghost rate) reshuffles only the stream that knob
// reads, not every other draw in the session.
//
// Contract: DeriveSeed(seed, name, index) is a pure function (FNV-1a of the
// name mixed with SplitMix64), identical on every platform. Uniform01 and
// Gaussian are written here rather than using std::*_distribution, whose
// algorithms differ between standard libraries: the same seed then gives
// byte-identical output with libstdc++ and libc++.
//
// Stream names used by calib/sim (keep them stable; they are part of the
// seed derivation a truth file can be regenerated from):
//   "sensor.params/<joint>"   true sensor curve parameters
//   "sensor.noise/<joint>"    per-sample sensor noise and spikes
//   "jig/<joint>"             jig placement errors and jig readings
//   "sites/<marker id>"       true site perturbation
//   "mocap.transform"         the mocap->model rigid transform
//   "mocap.noise/<marker id>" per-sample marker noise
//   "mocap.occlusion/<marker id>", "mocap.ghost/<marker id>"
//   "clock.sensor", "clock.mocap"
//   "motion.tracking/<joint>"  tracking motion schedule (motion.cc)
//   "motion.loop/<thumb>-<finger>"  loop-closure poses (loop_closure.cc)
//   "session/<id>"             a session's own seed (simulator.cc)
//   "model.body/<body>", "model.axis/<joint>", "model.joint_pos/<joint>",
//   "model.fingertip/<fingertip>"  the true hand's model error (model_error.cc)
//
// Example:
//   std::mt19937_64 rng = calib::sim::MakeRng(seed, "jig/FFJ3");
//   double e_deg = 2.0 * calib::sim::Gaussian(rng);
#ifndef CALIB_CALIB_SIM_RNG_H_
#define CALIB_CALIB_SIM_RNG_H_

#include <cmath>
#include <cstdint>
#include <random>
#include <string_view>

namespace calib::sim {

// SplitMix64's finaliser: a bijective avalanche of 64 bits.
inline uint64_t MixBits(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// The seed of stream `name` (index `index`) of a session seeded with `seed`.
inline uint64_t DeriveSeed(uint64_t seed, std::string_view name, uint64_t index = 0) {
  uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a 64
  for (char c : name) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001b3ULL;
  }
  return MixBits(MixBits(seed) ^ MixBits(h) ^ MixBits(index + 0x632be59bd9b4e019ULL));
}

inline std::mt19937_64 MakeRng(uint64_t seed, std::string_view name, uint64_t index = 0) {
  return std::mt19937_64(DeriveSeed(seed, name, index));
}

// Uniform in [0, 1) with 53 random bits.
inline double Uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

// Uniform in [lo, hi).
inline double Uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * Uniform01(rng);
}

// Uniform integer in [lo, hi] (inclusive); the modulo bias is < 2^-40 for
// the small ranges used here.
inline int64_t UniformInt(std::mt19937_64& rng, int64_t lo, int64_t hi) {
  const uint64_t span = static_cast<uint64_t>(hi - lo) + 1;
  return lo + static_cast<int64_t>(rng() % span);
}

// Standard normal by Box-Muller (one value per call: simpler to keep
// deterministic than caching the pair).
inline double Gaussian(std::mt19937_64& rng) {
  const double u1 = 1.0 - Uniform01(rng);  // (0, 1]: log is finite
  const double u2 = Uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

}  // namespace calib::sim

#endif  // CALIB_CALIB_SIM_RNG_H_
