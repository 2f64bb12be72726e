// Writes valid models (f32, int8 experts, int8 everywhere, int4 experts, dense routing) into a
// directory as the fuzzer's seed corpus, so it starts from files that get past the verifier.
#include <cstdio>
#include <string>

#include "test_model.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_seed <corpus-dir>\n");
    return 2;
  }
  using smodp::testing::TestModelOptions;
  struct Seed {
    const char* name;
    TestModelOptions opts;
    bool dense;
  };
  TestModelOptions f32, experts, all, int4, plain;
  f32.int8_experts = false;
  all.int8_all_linear = true;
  int4.int4_experts = true;
  plain.tasks = 0;
  plain.skills = 0;
  const Seed seeds[] = {{"tiny_f32", f32, false},
                        {"tiny_experts", experts, false},
                        {"tiny_all", all, false},
                        {"tiny_experts_int4", int4, false},
                        {"tiny_dense", plain, true}};
  for (const Seed& s : seeds) {
    auto cfg = smodp::testing::tiny_config();
    if (s.dense) cfg.routing = smodp::models::RoutingMode::kDense;
    // Small widths keep the seeds short, so the fuzzer's mutations hit structure more often.
    cfg.d_model = 8;
    cfg.n_heads = 2;
    cfg.expert_hidden = 8;
    cfg.router_hidden = 4;
    cfg.skill_hidden = 8;
    cfg.text_dim = 4;
    cfg.image_size = 16;
    cfg.tokens_per_view = 1;
    cfg.cnn_channels[0] = 4;
    cfg.cnn_channels[1] = 4;
    cfg.gn_groups = 2;
    const auto file = smodp::testing::build_test_model(cfg, s.opts);
    const std::string path = std::string(argv[1]) + "/" + s.name + ".smodp";
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f || std::fwrite(file.data(), 1, file.size(), f) != file.size()) {
      std::fprintf(stderr, "fuzz_seed: cannot write %s\n", path.c_str());
      return 1;
    }
    std::fclose(f);
    std::printf("%s: %zu bytes\n", path.c_str(), file.size());
  }
  return 0;
}
