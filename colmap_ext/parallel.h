#pragma once

// A minimal parallel loop over [0, n) for per-pixel, per-voxel and per-pair
// work (depth refinement, the fast SfM path; std::thread, no OpenMP).

#include <algorithm>
#include <thread>
#include <vector>

namespace treemorph {

// Calls fn(thread_index, begin, end) on num_threads contiguous chunks of
// [0, n) (fewer when n is small) and waits for all of them. fn must not
// throw.
template <typename Fn>
void ParallelFor(int n, int num_threads, const Fn& fn) {
  if (n <= 0) return;
  const int threads = std::max(1, std::min(num_threads, n));
  if (threads == 1) {
    fn(0, 0, n);
    return;
  }
  std::vector<std::thread> workers;
  workers.reserve(threads - 1);
  const int chunk = (n + threads - 1) / threads;
  for (int t = 1; t < threads; ++t) {
    const int begin = t * chunk;
    const int end = std::min(n, begin + chunk);
    if (begin >= end) break;
    workers.emplace_back([&fn, t, begin, end] { fn(t, begin, end); });
  }
  fn(0, 0, std::min(n, chunk));
  for (auto& w : workers) w.join();
}

}  // namespace treemorph
