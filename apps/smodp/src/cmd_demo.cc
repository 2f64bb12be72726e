// `smodp demo`: the options of both pipelines (demo.h) and the choice between them.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "demo.h"

namespace smodp::cli {

#if SMODP_HAVE_DEMO
int run_demo(int argc, char** argv) {
  CLI::App app{
      "What the SDK does, on the simulated robot. By default, from the shipped edge model: "
      "closed-loop success on multi (int8 and float32), the paper's few-shot transfer (a few "
      "demonstrations of each new ood task, only the skill predictor and routers trained, "
      "experts frozen) against the same model zero-shot, and the deployed model's profile per "
      "expert, with one summary table. --from-scratch instead collects demonstrations, trains "
      "a model from nothing, converts and evaluates it. Stages whose outputs are already in "
      "--out with the same options are reused.",
      "smodp demo"};
  demo::ShippedOptions so;
  demo::ScratchOptions fo;
  bool scratch = false, quick = false;
  int episodes = -1, batch = 32;
  uint64_t seed = 0;
  std::string out = "out/demo";
  app.add_option("--out", out, "output directory")->capture_default_str();
  app.add_option("--episodes", episodes, "evaluation episodes per multi task (default 5)");
  app.add_option("--batch", batch, "training batch")->capture_default_str();
  app.add_option("--seed", seed, "seed")->capture_default_str();
  app.add_flag("--quick", quick, "a minute-long run that checks every stage connects");
  app.add_option("--model", so.model, "the model to start from (default: the shipped edge model)");
  app.add_option("--transfer-demos", so.transfer_demos, "demonstrations per ood task")
      ->check(CLI::Range(1, 50))
      ->capture_default_str();
  app.add_option("--transfer-steps", so.transfer_steps, "transfer training steps at most")
      ->capture_default_str();
  app.add_option("--transfer-minutes", so.transfer_minutes, "transfer training time at most")
      ->capture_default_str();
  app.add_option("--transfer-episodes", so.transfer_episodes, "ood episodes per task")
      ->check(CLI::Range(1, 50))
      ->capture_default_str();
  app.add_option("--profile-episodes", so.profile_episodes, "profiled episodes per multi task")
      ->check(CLI::Range(1, 50))
      ->capture_default_str();
  auto* fs = app.add_flag("--from-scratch", scratch,
                          "collect, train from nothing, convert and evaluate instead");
  const auto needs_scratch = [&](CLI::Option* opt) { opt->needs(fs); };
  needs_scratch(app.add_option("--config", fo.config, "with --from-scratch: config to train")
                    ->capture_default_str());
  needs_scratch(app.add_option("--demos", fo.demos, "with --from-scratch: demonstrations per task")
                    ->capture_default_str());
  needs_scratch(app.add_option("--steps", fo.steps, "with --from-scratch: training steps at most")
                    ->capture_default_str());
  needs_scratch(
      app.add_option("--train-minutes", fo.train_minutes, "with --from-scratch: time at most")
          ->capture_default_str());
  needs_scratch(app.add_option("--n-exec", fo.n_exec,
                               "with --from-scratch: actions executed per chunk, stored in the "
                               "converted models")
                    ->check(CLI::PositiveNumber)
                    ->capture_default_str());
  needs_scratch(app.add_option("--tasks", fo.tasks, "with --from-scratch: multi task indices"));
  CLI11_PARSE(app, argc, argv);
  try {
    if (scratch) {
      fo.out = out, fo.batch = batch, fo.seed = seed;
      if (episodes > 0) fo.episodes = episodes;
      if (quick) {
        fo.config = "tiny", fo.demos = 2, fo.heldout_demos = 1, fo.steps = 20, fo.batch = 8;
        fo.episodes = 1, fo.train_minutes = 2;
        if (fo.tasks.empty()) fo.tasks = {0, 1};
      }
      return demo::from_scratch(fo);
    }
    so.out = out, so.batch = batch, so.seed = seed, so.quick = quick;
    if (episodes > 0) so.episodes = episodes;
    if (quick) {
      so.episodes = 1, so.transfer_demos = 1, so.transfer_steps = 5, so.batch = 8;
      so.transfer_episodes = 1;
    }
    if (so.model.empty()) so.model = demo::find_shipped_model(argv[0]);
    return demo::shipped(so);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp demo: error: %s\n", e.what());
    return 1;
  }
}
#else
int run_demo(int, char**) {
  std::fprintf(stderr,
               "smodp demo: needs the trainer, the converter and the simulator in this build\n");
  return 2;
}
#endif

}  // namespace smodp::cli
