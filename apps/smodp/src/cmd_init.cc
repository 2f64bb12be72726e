#include <CLI/CLI.hpp>
#include <cstdio>

#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"

namespace smodp::cli {

int run_init(int argc, char** argv) {
  CLI::App app{
      "Write a randomly initialised checkpoint (safetensors, config stored inside), "
      "initialised as the trainer does, so every config can be converted, run and "
      "benchmarked before any training.",
      "smodp init"};
  std::string config, out;
  uint64_t seed = 0;
  app.add_option("--config,-c", config,
                 "built-in config name (tiny, edge, paper, aloha) or JSON file")
      ->required();
  app.add_option("--seed", seed, "seed of the initialisation")->capture_default_str();
  app.add_option("-o,--out", out, "output checkpoint (.safetensors)")->required();
  CLI11_PARSE(app, argc, argv);
  try {
    const auto cfg = models::load_config(config);
    std::fprintf(stderr, "init: config %s, %lld parameters, seed %llu\n", cfg.name,
                 static_cast<long long>(models::parameter_count(cfg)),
                 static_cast<unsigned long long>(seed));
    const auto ck = models::init_checkpoint(cfg, seed);
    models::write_checkpoint(ck, out);
    std::fprintf(stderr, "init: wrote %s\n", out.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp init: error: %s\n", e.what());
    return 1;
  }
  return 0;
}

}  // namespace smodp::cli
