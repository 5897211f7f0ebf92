// A minimal deterministic parallel-for over [0, n): contiguous chunks on std::threads. Results must
// not depend on the thread count (each index writes only its own outputs).
#pragma once

#include <algorithm>
#include <thread>
#include <vector>

namespace facerig {

inline int DefaultThreads() { return std::max(1u, std::thread::hardware_concurrency()); }

template <typename F>
void ParallelFor(int n, F&& fn, int threads = 0) {
  if (threads <= 0) threads = DefaultThreads();
  threads = std::min(threads, std::max(1, n));
  if (threads == 1) {
    for (int i = 0; i < n; ++i) fn(i);
    return;
  }
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) {
    int begin = static_cast<int>(static_cast<long long>(n) * t / threads);
    int end = static_cast<int>(static_cast<long long>(n) * (t + 1) / threads);
    pool.emplace_back([&fn, begin, end] {
      for (int i = begin; i < end; ++i) fn(i);
    });
  }
  for (auto& th : pool) th.join();
}

}  // namespace facerig
