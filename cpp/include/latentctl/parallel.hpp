#pragma once
/// \file parallel.hpp
/// A minimal parallel-for over index ranges with std::thread: batch entry points split their N states into
/// contiguous chunks, one per thread, each with its own data buffers.

#include <algorithm>
#include <exception>
#include <functional>
#include <thread>
#include <vector>

namespace latentctl {

/// Number of threads batch calls use (0 = hardware concurrency).
int numThreads();
void setNumThreads(int n);

/// Call body(begin, end) on disjoint chunks covering [0, n). Runs inline for small n. The first exception
/// thrown by a chunk is rethrown after all threads have joined.
void parallelFor(long n, const std::function<void(long, long)>& body, long min_chunk = 64);

}  // namespace latentctl
