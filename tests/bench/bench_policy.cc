// act() per chunk for the tiny, edge and paper configs, from `smodp init` checkpoints converted
// in-process: int8 experts with sparse dispatch against float32 with dense experts (every
// expert on every token, masked gates), with the machine's floor as counters.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/diffusion.h"
#include "smodp/runtime/cost.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/tools.h"

namespace {

using namespace smodp;

struct Loaded {
  converter::ConvertResult file;
  runtime::ModelView view;
};

// One converted model per (config, quantisation), built on first use: the paper config's
// checkpoint takes a while to initialise.
Loaded& model(const std::string& config, converter::Quantize q) {
  static std::map<std::string, std::unique_ptr<Loaded>> cache;
  const std::string key = config + "/" + converter::to_string(q);
  auto& slot = cache[key];
  if (!slot) {
    const auto ck = models::init_checkpoint(models::load_config(config), 1);
    converter::ConvertOptions o;
    o.quantize = q;
    o.verify = false;
    slot = std::make_unique<Loaded>();
    slot->file = converter::convert(ck, o);
    const auto s = runtime::load_model(slot->file.data(), slot->file.size(), &slot->view);
    if (!s.ok()) std::abort();
  }
  return *slot;
}

double read_gbps() {
  static const double v = [] {
    std::vector<uint8_t> buf(size_t{256} << 20, 1);
    return runtime::measure_read_bandwidth(buf.data(), buf.size());
  }();
  return v;
}

void run(benchmark::State& state, const std::string& config, bool int8_sparse) {
  Loaded& m =
      model(config, int8_sparse ? converter::Quantize::kExperts : converter::Quantize::kNone);
  const auto& c = m.view.config();
  void* arena = std::aligned_alloc(64, (m.view.arena_bytes() + 63) / 64 * 64);
  runtime::PolicyOptions o;
  o.fp32 = !int8_sparse;
  o.dense_experts = !int8_sparse;
  runtime::Policy p;
  auto s = runtime::Policy::create(m.view, arena, m.view.arena_bytes(), o, &p);
  if (!s.ok()) {
    state.SkipWithError(s.message);
    std::free(arena);
    return;
  }
  std::vector<std::vector<uint8_t>> images(c.n_views * c.n_frames);
  std::vector<const uint8_t*> ptrs;
  for (size_t i = 0; i < images.size(); ++i) {
    images[i].resize(static_cast<size_t>(c.image_size) * c.image_size * 3);
    for (size_t k = 0; k < images[i].size(); ++k)
      images[i][k] = static_cast<uint8_t>(models::noise_word(i, k) >> 56);
    ptrs.push_back(images[i].data());
  }
  std::vector<float> proprio(c.proprio_dim, 0.1f), goal(c.text_dim, 0.05f);
  runtime::Observation obs;
  obs.images = ptrs.data();
  obs.image_count = static_cast<int>(ptrs.size());
  obs.image_width = obs.image_height = c.image_size;
  obs.proprio = proprio.data();
  obs.proprio_dim = c.proprio_dim;
  runtime::ActResult r;
  uint64_t seed = 0;
  for (auto _ : state) {
    s = p.act(obs, runtime::Goal::raw(goal.data(), c.text_dim), seed++, &r);
    benchmark::DoNotOptimize(r.actions);
  }
  const auto cost = runtime::chunk_cost(m.view, !int8_sparse);
  const double gbps = read_gbps();
  const double rate = runtime::measure_i8_mac_rate(p.kernel_path());
  const double floor_ms = std::max(cost.weight_bytes / (gbps * 1e9), cost.macs / rate) * 1e3;
  state.counters["weight_MB"] = cost.weight_bytes / 1e6;
  state.counters["GMAC"] = cost.macs / 1e9;
  state.counters["read_GBps"] = gbps;
  state.counters["floor_ms"] = floor_ms;
  state.counters["file_MB"] = m.file.size() / 1e6;
  std::free(arena);
}

void register_all() {
  for (const char* cfg : {"tiny", "edge", "paper"}) {
    for (bool int8_sparse : {true, false}) {
      const std::string name =
          std::string("act/") + cfg + (int8_sparse ? "/int8_sparse" : "/fp32_dense");
      auto* b = benchmark::RegisterBenchmark(
          name.c_str(), [cfg, int8_sparse](benchmark::State& st) { run(st, cfg, int8_sparse); });
      b->Unit(benchmark::kMillisecond)->MinTime(std::string(cfg) == "paper" ? 2.0 : 0.5);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
