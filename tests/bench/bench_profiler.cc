// The profiler's cost: act() on int8-expert models (tiny, edge) with profiling off and on.
// BM_ProfilerOverhead alternates the two policies chunk by chunk in one run, so both see the
// same machine state, and reports their ratio; the Off/On benchmarks give each alone.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/diffusion.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/profiler.h"

namespace {

using namespace smodp;

struct Bench {
  converter::ConvertResult file;
  runtime::ModelView view;
  std::vector<uint64_t> prof_mem;
  runtime::Profiler prof;
  void* arena_off = nullptr;
  void* arena_on = nullptr;
  runtime::Policy off, on;
  std::vector<std::vector<uint8_t>> images;
  std::vector<const uint8_t*> ptrs;
  std::vector<float> proprio;
  runtime::Observation obs;
};

Bench& bench(const std::string& config) {
  static std::map<std::string, std::unique_ptr<Bench>> cache;
  auto& b = cache[config];
  if (b) return *b;
  b = std::make_unique<Bench>();
  converter::ConvertOptions o;
  o.verify = false;
  converter::TaskEntry t;
  t.name = t.instruction = "task";
  const auto ck = models::init_checkpoint(models::load_config(config), 1);
  t.embedding.assign(ck.config.text_dim, 0.1f);
  o.tasks.push_back(t);
  b->file = converter::convert(ck, o);
  if (!runtime::load_model(b->file.data(), b->file.size(), &b->view).ok()) std::abort();
  const auto& c = b->view.config();
  // Room for the log of every chunk a benchmark runs is not needed: once full, events are
  // counted as dropped and the totals go on, at the same cost.
  b->prof_mem.resize(runtime::Profiler::required_bytes(c, 64) / 8 + 1);
  if (!b->prof.init(c, 64, b->prof_mem.data(), b->prof_mem.size() * 8).ok()) std::abort();
  const size_t bytes = (b->view.arena_bytes() + 63) / 64 * 64;
  b->arena_off = std::aligned_alloc(64, bytes);
  b->arena_on = std::aligned_alloc(64, bytes);
  runtime::PolicyOptions po;
  if (!runtime::Policy::create(b->view, b->arena_off, bytes, po, &b->off).ok()) std::abort();
  po.profiler = &b->prof;
  if (!runtime::Policy::create(b->view, b->arena_on, bytes, po, &b->on).ok()) std::abort();
  const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
  b->images.assign(c.n_views * c.n_frames, std::vector<uint8_t>(px));
  for (size_t i = 0; i < b->images.size(); ++i) {
    for (size_t k = 0; k < px; ++k)
      b->images[i][k] = static_cast<uint8_t>(models::noise_word(i, k) >> 56);
    b->ptrs.push_back(b->images[i].data());
  }
  b->proprio.assign(c.proprio_dim, 0.1f);
  b->obs.images = b->ptrs.data();
  b->obs.image_count = static_cast<int>(b->ptrs.size());
  b->obs.image_width = b->obs.image_height = c.image_size;
  b->obs.proprio = b->proprio.data();
  b->obs.proprio_dim = c.proprio_dim;
  return *b;
}

void act(runtime::Policy& p, const runtime::Observation& obs, uint64_t seed) {
  runtime::ActResult r;
  if (!p.act(obs, runtime::Goal::task(0), seed, &r).ok()) std::abort();
  benchmark::DoNotOptimize(r.actions[0]);
}

void BM_Off(benchmark::State& state, const std::string& config) {
  Bench& b = bench(config);
  uint64_t i = 0;
  for (auto _ : state) act(b.off, b.obs, i++);
}

void BM_On(benchmark::State& state, const std::string& config) {
  Bench& b = bench(config);
  b.prof.clear();
  uint64_t i = 0;
  for (auto _ : state) act(b.on, b.obs, i++);
  state.counters["events_dropped"] = static_cast<double>(b.prof.dropped_events());
}

// Thread CPU time: on a shared machine, wall time mostly measures the other processes.
double cpu_seconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + t.tv_nsec * 1e-9;
}

// One iteration: the same chunk off and on (which goes first alternates), each timed in
// thread CPU time; the ratio of their sums.
void BM_ProfilerOverhead(benchmark::State& state, const std::string& config) {
  Bench& b = bench(config);
  double off_s = 0, on_s = 0;
  uint64_t i = 0;
  for (auto _ : state) {
    b.prof.clear();  // keeps every chunk's events in the log, as a profile run would
    for (int k = 0; k < 2; ++k) {
      const bool on = (k == 0) == (i % 2 == 0);
      const double t0 = cpu_seconds();
      act(on ? b.on : b.off, b.obs, i);
      (on ? on_s : off_s) += cpu_seconds() - t0;
    }
    ++i;
  }
  state.counters["off_ms"] = off_s / i * 1e3;
  state.counters["on_ms"] = on_s / i * 1e3;
  state.counters["on_over_off"] = on_s / off_s;
  state.counters["events_per_chunk"] = static_cast<double>(b.prof.event_count());
}

BENCHMARK_CAPTURE(BM_Off, tiny, std::string("tiny"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_On, tiny, std::string("tiny"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ProfilerOverhead, tiny, std::string("tiny"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Off, edge, std::string("edge"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_On, edge, std::string("edge"))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ProfilerOverhead, edge, std::string("edge"))->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
