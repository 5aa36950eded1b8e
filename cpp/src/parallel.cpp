/// \file parallel.cpp

#include "latentctl/parallel.hpp"

#include <atomic>
#include <mutex>
#include <system_error>

namespace latentctl {
namespace {
std::atomic<int> g_num_threads{0};
}

int numThreads() {
  const int n = g_num_threads.load();
  if (n > 0) return n;
  // Read once: glibc answers hardware_concurrency by reading /sys (an open and a parse, ~6 us), which every
  // call of the core, single states included, used to pay.
  static const int hardware = [] {
    const unsigned hw = std::thread::hardware_concurrency();
    return hw > 0 ? static_cast<int>(hw) : 1;
  }();
  return hardware;
}

void setNumThreads(int n) { g_num_threads.store(n < 0 ? 0 : n); }

void parallelFor(long n, const std::function<void(long, long)>& body, long min_chunk) {
  if (n <= 0) return;
  const long threads = std::min<long>(numThreads(), (n + min_chunk - 1) / min_chunk);
  if (threads <= 1) {
    body(0, n);
    return;
  }
  std::vector<std::thread> pool;
  std::exception_ptr error;
  std::mutex error_mutex;
  const long chunk = (n + threads - 1) / threads;
  auto run = [&](long begin, long end) {
    try {
      body(begin, end);
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  };
  // The last chunk runs on the calling thread: one thread fewer to start (tens of microseconds each here).
  long t = 0;
  for (; t < threads - 1; ++t) {
    const long begin = t * chunk, end = std::min(n, begin + chunk);
    if (begin >= end) break;
    try {
      pool.emplace_back(run, begin, end);
    } catch (const std::system_error&) {
      break;  // no more threads (memory or pid limits): this thread does the rest below
    }
  }
  // the last chunk, and any no thread could be started for, run here, one after another
  for (; t < threads; ++t) {
    const long begin = t * chunk, end = std::min(n, begin + chunk);
    if (begin >= end) break;
    run(begin, end);
  }
  for (auto& th : pool) th.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace latentctl
