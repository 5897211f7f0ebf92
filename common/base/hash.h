// Stateless 64-bit hashing for seeded, order-independent randomness (splitmix64 finalizer): the same
// inputs give the same numbers on every thread, so renders and sim faults stay deterministic.
#pragma once

#include <cmath>
#include <cstdint>

namespace facerig {

inline uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A hash mapped to [0, 1) with 53 bits.
inline double HashToUnit(uint64_t h) { return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0); }

// A standard normal deviate from one hash (Box-Muller on two 53-bit uniforms).
inline double HashToGauss(uint64_t h) {
  const double u1 = (static_cast<double>(h >> 11) + 0.5) * (1.0 / 9007199254740992.0);
  const double u2 = HashToUnit(Mix64(h));
  return std::sqrt(-2 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

}  // namespace facerig
