// Counts global operator new calls, for the tests that a per-step path
// allocates nothing: replaces the global operator new/delete of the test
// program that includes it. Include it in exactly one translation unit per
// test program; read griplab::test::allocations() before and after the code
// under test.
#pragma once

#include <atomic>
#include <cstdlib>
#include <new>

namespace griplab::test {
inline std::atomic<long> g_allocations{0};
inline long allocations() { return g_allocations.load(); }
}  // namespace griplab::test

void* operator new(std::size_t n) {
  ++griplab::test::g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
// GCC pairs the inlined library new with this free and warns; they match.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
