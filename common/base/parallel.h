// A minimal deterministic parallel-for over [0, n) on std::threads. The indices are handed out in
// chunks of about n / (16 x threads) from a shared counter, so uneven work (image rows of which only
// some are in a mask) spreads over the threads. Results must not depend on the thread count or the
// order (each index writes only its own outputs).
#pragma once

#include <algorithm>
#include <atomic>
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
  const int chunk = std::max(1, n / (16 * threads));
  std::atomic<int> next{0};
  auto work = [&fn, &next, n, chunk] {
    for (;;) {
      int begin = next.fetch_add(chunk, std::memory_order_relaxed);
      if (begin >= n) return;
      int end = std::min(n, begin + chunk);
      for (int i = begin; i < end; ++i) fn(i);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();  // the calling thread takes its share too
  for (auto& th : pool) th.join();
}

}  // namespace facerig
