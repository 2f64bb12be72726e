// Profiling must keep act() allocation-free: this binary counts every heap allocation (malloc
// and operator new are replaced) while profiled chunks run, in every routing mode.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "smodp/runtime/policy.h"
#include "smodp/runtime/profiler.h"
#include "test_model.h"

#if defined(__SANITIZE_ADDRESS__)
#define SMODP_PROF_COUNT 0  // the sanitizer replaces malloc itself
#else
#define SMODP_PROF_COUNT 1
#endif

namespace {
std::atomic<bool> g_on{false};
std::atomic<long> g_count{0};
void count() {
  if (g_on.load(std::memory_order_relaxed)) g_count.fetch_add(1);
}
}  // namespace

#if SMODP_PROF_COUNT
extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
void* malloc(size_t n) {
  count();
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t m) {
  count();
  return __libc_calloc(n, m);
}
void* realloc(void* p, size_t n) {
  count();
  return __libc_realloc(p, n);
}
void* aligned_alloc(size_t a, size_t n) {
  count();
  return __libc_memalign(a, n);
}
int posix_memalign(void** p, size_t a, size_t n) {
  count();
  *p = __libc_memalign(a, n);
  return *p ? 0 : 12;
}
void free(void* p) {
  __libc_free(p);
}
}
void* operator new(size_t n) {
  count();
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) {
  return operator new(n);
}
void* operator new(size_t n, std::align_val_t a) {
  count();
  if (void* p = __libc_memalign(static_cast<size_t>(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n, std::align_val_t a) {
  return operator new(n, a);
}
void operator delete(void* p) noexcept {
  __libc_free(p);
}
void operator delete[](void* p) noexcept {
  __libc_free(p);
}
void operator delete(void* p, size_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, size_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
#endif

namespace smodp::runtime {
namespace {

TEST(ProfilerAlloc, CounterCounts) {
  if (!SMODP_PROF_COUNT) GTEST_SKIP() << "not counted under AddressSanitizer";
  g_count = 0;
  g_on = true;
  auto* v = new std::vector<int>(10);
  g_on = false;
  delete v;
  EXPECT_GE(g_count.load(), 2);
}

TEST(ProfilerAlloc, ProfiledActNeverAllocates) {
  if (!SMODP_PROF_COUNT) GTEST_SKIP() << "not counted under AddressSanitizer";
  for (auto rt :
       {models::RoutingMode::kSkill, models::RoutingMode::kNoise, models::RoutingMode::kDense})
    for (auto a : {models::AttentionMode::kBlock, models::AttentionMode::kFull}) {
      auto c = testing::tiny_config();
      c.routing = rt;
      c.attention = a;
      testing::TestModel m(c, testing::Quant::kExperts);
      std::vector<uint64_t> mem(Profiler::required_bytes(c, 2) / 8 + 1);
      Profiler prof;
      ASSERT_TRUE(prof.init(c, 2, mem.data(), mem.size() * 8).ok());
      auto arena = testing::aligned_bytes(m.arena_bytes());
      PolicyOptions o;
      o.profiler = &prof;
      Policy p;
      ASSERT_TRUE(Policy::create(m.weights(), arena.get(), m.arena_bytes(), o, &p).ok());
      testing::TestObservation obs(c);
      const Observation ov = obs.view(c);
      ActResult r;
      Status s;
      g_count = 0;
      g_on = true;
      for (int i = 0; i < 5 && s.ok(); ++i)  // past the log's capacity: dropping is free too
        s = p.act(ov, Goal::task(i % 3), static_cast<uint64_t>(i), &r);
      prof.clear();
      g_on = false;
      ASSERT_TRUE(s.ok()) << s.message;
      EXPECT_GT(prof.ready(), 0);
      EXPECT_EQ(g_count.load(), 0) << models::to_string(rt) << "/" << models::to_string(a);
    }
}

}  // namespace
}  // namespace smodp::runtime
