// `smodp bench`: per-chunk latency of a model file against the machine's floor, measured in
// the same run.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "smodp/models/diffusion.h"
#include "smodp/runtime/cost.h"
#include "smodp/runtime/model.h"
#include "smodp/runtime/model_file.h"
#include "smodp/runtime/policy.h"
#include "smodp/runtime/tools.h"

namespace smodp::cli {

int run_bench(int argc, char** argv) {
  CLI::App app{
      "Benchmark act() on a .smodp model: per-chunk median and p99 latency, and the "
      "machine's floor for the same chunk (weight bytes / read bandwidth, MACs / the int8 "
      "instruction peak of the kernel path) measured in the same run. The kernel's own "
      "in-cache rate is reported beside the peak. The floor is one core's.",
      "smodp bench"};
  std::string model, kernel = "auto";
  int threads = 1, chunks = 20;
  bool dense = false, json = false, fp32 = false;
  app.add_option("--model,-m", model, "model file (.smodp)")->required();
  app.add_option("--threads", threads, "threads act() computes on, the calling thread included")
      ->capture_default_str();
  app.add_option("--kernel", kernel, "kernel path: auto, scalar, avx2, avxvnni, vnni, neon")
      ->capture_default_str();
  app.add_flag("--dense", dense, "run every expert on every token with masked gates");
  app.add_flag("--fp32", fp32, "float32 path (needs a --quantize none model)");
  app.add_option("--chunks", chunks, "timed chunks (after one warm-up chunk)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_flag("--json", json, "print the result as JSON");
  CLI11_PARSE(app, argc, argv);
  runtime::PolicyOptions opts;
  if (!runtime::parse_kernel_path(kernel.c_str(), &opts.kernel)) {
    std::fprintf(stderr, "smodp bench: unknown kernel path '%s'\n", kernel.c_str());
    return 2;
  }
  opts.dense_experts = dense;
  opts.fp32 = fp32;
  opts.threads = threads;

  // Resident memory before the model is mapped: what the tool itself (its libraries) holds.
  const uint64_t rss_before = runtime::process_memory().rss;
  runtime::ModelFile file;
  if (const runtime::Status s = runtime::ModelFile::open(model.c_str(), &file); !s.ok()) {
    std::fprintf(stderr, "smodp bench: %s\n", s.message);
    return 1;
  }
  const runtime::ModelView& view = file.view();
  const size_t size = view.file_bytes();
  int rc = 0;
  void* arena = nullptr;
  do {
    runtime::Status s;
    const auto& c = view.config();
    arena = std::aligned_alloc(runtime::kArenaAlignment, (view.arena_bytes() + 63) / 64 * 64);
    runtime::Policy policy;
    s = runtime::Policy::create(view, arena, view.arena_bytes(), opts, &policy);
    if (!s.ok()) {
      std::fprintf(stderr, "smodp bench: %s: %s\n", runtime::to_string(s.code), s.message);
      rc = 1;
      break;
    }
    std::vector<std::vector<uint8_t>> images(c.n_views * c.n_frames);
    std::vector<const uint8_t*> ptrs;
    const size_t px = static_cast<size_t>(c.image_size) * c.image_size * 3;
    for (size_t i = 0; i < images.size(); ++i) {
      images[i].resize(px);
      for (size_t k = 0; k < px; ++k)
        images[i][k] = static_cast<uint8_t>(models::noise_word(i, k) >> 56);
      ptrs.push_back(images[i].data());
    }
    std::vector<float> proprio(c.proprio_dim, 0.1f), goal(c.text_dim, 0.0f);
    for (int i = 0; i < c.text_dim; ++i) goal[i] = (i % 7) * 0.05f - 0.15f;
    runtime::Observation obs;
    obs.images = ptrs.data();
    obs.image_count = static_cast<int>(ptrs.size());
    obs.image_width = obs.image_height = c.image_size;
    obs.proprio = proprio.data();
    obs.proprio_dim = c.proprio_dim;
    const runtime::Goal g = view.task_count() > 0 ? runtime::Goal::task(0)
                                                  : runtime::Goal::raw(goal.data(), c.text_dim);
    runtime::ActResult r;
    std::vector<double> ms;
    for (int i = 0; i <= chunks && s.ok(); ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      s = policy.act(obs, g, static_cast<uint64_t>(i), &r);
      const auto t1 = std::chrono::steady_clock::now();
      if (i > 0) ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    if (!s.ok()) {
      std::fprintf(stderr, "smodp bench: %s: %s\n", runtime::to_string(s.code), s.message);
      rc = 1;
      break;
    }
    // Peak resident memory the model added (mapped file pages touched, the arena, the thread
    // pool's stacks, the test inputs), read before the floor's 256 MiB buffer exists.
    const uint64_t rss_growth = runtime::process_memory().peak_rss - rss_before;
    const uint64_t rss_bound = size + view.arena_bytes() + (uint64_t{4} << 20);
    const double median = runtime::percentile(ms, 0.5);
    const double p99 = runtime::percentile(ms, 0.99);

    // The floor, measured now on this machine: DRAM read bandwidth over a buffer far beyond
    // the last-level cache, and the instruction peak of the path's int8 multiply sequence
    // (not the kernel's own rate, which would make a slower kernel's floor more lenient).
    const size_t bw_bytes = size_t{256} << 20;
    std::vector<uint8_t> buf(bw_bytes, 1);
    const double gbps = runtime::measure_read_bandwidth(buf.data(), buf.size());
    const double peak_rate = runtime::measure_i8_peak_rate(policy.kernel_path());
    const double kernel_rate = runtime::measure_i8_mac_rate(policy.kernel_path());
    const runtime::ChunkCost cost = runtime::chunk_cost(view, dense);
    const double bw_ms = static_cast<double>(cost.weight_bytes) / (gbps * 1e9) * 1e3;
    const double mac_ms = static_cast<double>(cost.macs) / peak_rate * 1e3;
    const double floor_ms = std::max(bw_ms, mac_ms);
    if (json) {
      std::printf(
          "{\"model\": \"%s\", \"kernel\": \"%s\", \"dense\": %s, \"fp32\": %s, \"chunks\": %d, "
          "\"median_ms\": %.4f, \"p99_ms\": %.4f, \"weight_bytes\": %llu, \"macs\": %llu, "
          "\"read_gbps\": %.3f, \"i8_peak_gmacs\": %.3f, \"i8_kernel_gmacs\": %.3f, "
          "\"memory_floor_ms\": %.4f, \"compute_floor_ms\": %.4f, \"floor_ms\": %.4f, "
          "\"ratio_to_floor\": %.3f, \"threads\": %d, \"file_bytes\": %zu, "
          "\"arena_bytes\": %llu, \"rss_growth_bytes\": %llu, \"rss_bound_bytes\": %llu}\n",
          c.name, runtime::to_string(policy.kernel_path()), dense ? "true" : "false",
          fp32 ? "true" : "false", chunks, median, p99,
          static_cast<unsigned long long>(cost.weight_bytes),
          static_cast<unsigned long long>(cost.macs), gbps, peak_rate / 1e9, kernel_rate / 1e9,
          bw_ms, mac_ms, floor_ms, median / floor_ms, policy.threads(), size,
          static_cast<unsigned long long>(view.arena_bytes()),
          static_cast<unsigned long long>(rss_growth), static_cast<unsigned long long>(rss_bound));
    } else {
      std::printf("model %s, kernel %s, %s experts%s, %d chunks, %d thread%s\n", c.name,
                  runtime::to_string(policy.kernel_path()), dense ? "dense" : "sparse",
                  fp32 ? ", fp32" : "", chunks, policy.threads(), policy.threads() > 1 ? "s" : "");
      std::printf("  latency   median %.3f ms   p99 %.3f ms\n", median, p99);
      std::printf("  chunk     %.1f MB of weights read, %.3f GMAC\n", cost.weight_bytes / 1e6,
                  cost.macs / 1e9);
      std::printf("  machine   read %.2f GB/s, int8 peak %.2f GMAC/s (kernel in cache %.2f)\n",
                  gbps, peak_rate / 1e9, kernel_rate / 1e9);
      std::printf("  floor     %.3f ms (memory %.3f ms, compute %.3f ms); median / floor %.2f\n",
                  floor_ms, bw_ms, mac_ms, median / floor_ms);
      std::printf("  memory    peak RSS growth %.2f MiB; file + arena + 4 MiB = %.2f MiB\n",
                  rss_growth / 1048576.0, rss_bound / 1048576.0);
    }
  } while (false);
  std::free(arena);
  return rc;
}

}  // namespace smodp::cli
