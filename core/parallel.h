#pragma once
// Runs one work loop on several threads (the loop itself claims items, e.g.
// from an atomic counter); with one thread, on the caller's.
#include <thread>
#include <vector>

namespace r3 {

template <class Work>
void run_on_threads(unsigned threads, Work& work) {
  if (threads <= 1) {
    work();
    return;
  }
  std::vector<std::thread> pool;
  for (unsigned t = 0; t < threads; ++t) pool.emplace_back([&work] { work(); });
  for (auto& t : pool) t.join();
}

}  // namespace r3
