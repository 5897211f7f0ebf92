// Stateless 64-bit hashing for seeded, order-independent randomness (splitmix64 finalizer): the same
// inputs give the same numbers on every thread, so renders and sim faults stay deterministic.
#pragma once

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

}  // namespace facerig
