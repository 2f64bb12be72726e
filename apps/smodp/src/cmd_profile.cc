// `smodp profile`: memory and latency per expert, the per-op breakdown and the denoising
// timeline, routing by skill; writes profile.json, trace.json and PNG pictures (docs/profiling.md).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#if SMODP_HAVE_PROFILE
#include "../profile/profile.h"
#endif

namespace smodp::cli {

int run_profile(int argc, char** argv) {
  CLI::App app{
      "Profile a .smodp model: per-(layer, expert) parameters, bytes, activation frequency, "
      "tokens and latency; per-op time and the denoising-step timeline; file, arena and process "
      "memory; routing statistics by skill. Writes DIR/profile.json, DIR/trace.json (Chrome "
      "trace, loads in Perfetto) and PNG pictures.",
      "smodp profile"};
  std::string model, data, annotations, suite, out = "profile", kernel = "auto";
  int episodes = 1, chunks = 0, threads = 1, every = 4;
  bool random = false, dense = false, quiet = false;
  uint64_t seed = 0;
  app.add_option("--model,-m", model, "model file (.smodp)")->required();
  auto* d = app.add_option("--data", data, "HDF5 demonstrations (file or directory)");
  app.add_option("--annotations", annotations, "skill annotations of --data (JSON)");
  auto* sm = app.add_option("--sim", suite, "closed-loop episodes of a simulated suite");
  app.add_option("--episodes", episodes, "episodes per task with --sim")->capture_default_str();
  auto* rnd = app.add_flag("--random", random, "random observations (the default source)");
  d->excludes(sm)->excludes(rnd);
  sm->excludes(rnd);
  app.add_option("--every", every, "with --data: profile every k-th step of each demo")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  app.add_option("--chunks", chunks,
                 "chunks to profile (default: 50 with --random, all with --data / --sim)")
      ->check(CLI::Range(0, 1000000));
  app.add_option("--threads", threads, "threads act() computes on (per-op times are wall time)")
      ->capture_default_str();
  app.add_option("--kernel", kernel, "kernel path: auto, scalar, avx2, avxvnni, vnni, neon")
      ->capture_default_str();
  app.add_flag("--dense", dense, "run every expert on every token with masked gates");
  app.add_option("--seed", seed, "seed of the --sim chunks")->capture_default_str();
  app.add_option("--out", out, "output directory")->capture_default_str();
  app.add_flag("--quiet,-q", quiet, "do not print the tables");
  CLI11_PARSE(app, argc, argv);
  if (!data.empty() && annotations.empty()) {
    std::fprintf(stderr, "smodp profile: --data needs --annotations\n");
    return 2;
  }
#if SMODP_HAVE_PROFILE
  try {
    profile::SessionOptions so;
    so.model = model;
    so.kernel = kernel;
    so.dense_experts = dense;
    so.threads = threads;
    const int limit = chunks > 0 ? chunks : (data.empty() && suite.empty() ? 50 : 0);
    so.max_chunks = limit > 0 ? std::min(limit, 1000) : 1000;
    profile::Session s(so);
    if (!data.empty())
      profile::run_demos(s, data, annotations, every, limit);
    else if (!suite.empty())
      profile::run_sim(s, suite, episodes, limit, seed);
    else
      for (int i = 0; i < limit; ++i) s.act_random(i);
    std::vector<std::string> pictures;
    const auto report = profile::write_report_files(s, out, &pictures);
    if (!quiet) std::printf("%s", profile::report_text(report).c_str());
    std::string drawn;
    for (const auto& p : pictures) drawn += ", " + p;
    std::printf("\nwrote %s/profile.json, %s/trace.json%s\n", out.c_str(), out.c_str(),
                drawn.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp profile: error: %s\n", e.what());
    return 1;
  }
#else
  std::fprintf(stderr, "smodp profile: needs OpenCV in this build (SMODP_WITH_OPENCV)\n");
  return 1;
#endif
}

}  // namespace smodp::cli
