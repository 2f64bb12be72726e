// `smodp demo`: the whole pipeline on the simulated robot in one command — demonstrations,
// training, int8 conversion, closed-loop evaluation of the float32 and int8 models side by
// side, the predicted-skill accuracy, and where the model's memory goes per expert.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#if __has_include("smodp/trainer/train.h") && __has_include("smodp/converter/convert.h") && \
                                                            SMODP_HAVE_SIM
#define SMODP_HAVE_DEMO 1
#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/collect.h"
#include "smodp/sim/eval.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/data.h"
#include "smodp/trainer/train.h"
#if SMODP_HAVE_PROFILE
#include "../profile/profile.h"
#endif
#endif

namespace smodp::cli {

#if SMODP_HAVE_DEMO
namespace {

using Clock = std::chrono::steady_clock;

struct DemoOptions {
  std::string out = "out/demo";
  // tiny trains fast enough on two cores to finish the demo in well under 30 minutes;
  // --config edge is the deployment model (give it more time with --train-minutes).
  std::string config = "tiny";
  int demos = 20;
  int heldout_demos = 2;
  int image_size = 64;
  int64_t steps = 6000;
  double train_minutes = 15.0;
  int batch = 32;
  int episodes = 5;
  // Replanning after 2 of the chunk's actions instead of the config's 8 lifts closed-loop
  // success on this simulator (docs/results.md); the converted models carry it.
  int n_exec = 2;
  std::vector<int> tasks;
  uint64_t seed = 0;
};

void banner(int i, int n, const std::string& what) {
  std::printf("\n== [%d/%d] %s\n", i, n, what.c_str());
  std::fflush(stdout);
}

// Every `every`-th step of held-out demonstrations: does the skill the policy predicts (the
// model's skill table entry nearest to z_hat) match the scripted expert's label?
double skill_accuracy(const std::string& model, const std::string& data_dir,
                      const std::string& annotations, int every, int* samples) {
  std::unique_ptr<sdk::PolicyRunner> runner;
  if (const auto s = sdk::PolicyRunner::load(model, sdk::RunnerOptions(), &runner); !s.ok())
    throw std::runtime_error(s.message);
  const auto& cfg = runner->config();
  const auto demos =
      trainer::read_demos(trainer::expand_data_paths({data_dir}), trainer::DataOptions(), &cfg);
  const auto ann = trainer::AnnotationSet::load(annotations);
  int correct = 0, total = 0;
  std::vector<const uint8_t*> images(static_cast<size_t>(cfg.n_views) * cfg.n_frames);
  for (const auto& d : demos) {
    const auto* a = ann.find(d.file_stem, d.instruction, d.name);
    if (!a) throw std::runtime_error(d.where() + ": no annotation");
    const auto segs = trainer::to_segments(*a, d.length, d.control_freq, d.where());
    const int task = runner->find_task(d.instruction);
    if (task < 0) throw std::runtime_error("the model has no task '" + d.instruction + "'");
    for (int t = 0; t < d.length; t += every) {
      for (int v = 0; v < cfg.n_views; ++v)
        for (int f = 0; f < cfg.n_frames; ++f)
          images[v * cfg.n_frames + f] = d.image(v, std::max(0, t - (cfg.n_frames - 1 - f)));
      runtime::Observation obs;
      obs.images = images.data();
      obs.image_count = static_cast<int>(images.size());
      obs.image_width = obs.image_height = cfg.image_size;
      obs.proprio = d.proprio.data() + static_cast<size_t>(t) * d.proprio_dim;
      obs.proprio_dim = d.proprio_dim;
      runtime::ActResult res;
      const auto s = runner->act(obs, runtime::Goal::task(task), static_cast<uint64_t>(t), &res);
      if (!s.ok()) throw std::runtime_error(std::string("policy: ") + s.message);
      std::string truth;
      for (const auto& sg : segs)
        if (t >= sg.start && t < sg.end) truth = sg.label;
      correct += res.skill_label && truth == res.skill_label;
      ++total;
    }
  }
  *samples = total;
  return total ? static_cast<double>(correct) / total : 0.0;
}

// The task and skill tables come from the training run, so the model carries the same
// embeddings it was trained with.
void convert_to(const models::Checkpoint& ck, const std::string& ckpt_path, converter::Quantize q,
                const std::string& run_dir, const std::string& out) {
  converter::ConvertOptions co;
  co.quantize = q;
  co.tasks = converter::load_tasks_file(run_dir + "/tasks.json", ck.config.text_dim);
  co.skills = converter::load_skills_file(run_dir + "/skills.json", ck.config.text_dim);
  co.source_name = std::filesystem::path(ckpt_path).filename().string();
  const auto r = converter::convert(ck, co);
  models::write_file_atomic(out, r.data(), r.size());
  std::printf("  %s: %.2f MiB (quantize %s, weights %.2f MiB as float32)\n", out.c_str(),
              r.size() / 1048576.0, converter::to_string(q), r.summary.f32_bytes / 1048576.0);
}

void expert_memory_table(const std::string& model) {
  std::unique_ptr<sdk::PolicyRunner> runner;
  if (const auto s = sdk::PolicyRunner::load(model, sdk::RunnerOptions(), &runner); !s.ok())
    throw std::runtime_error(s.message);
  const auto& v = runner->view();
  const auto& cfg = v.config();
  std::printf("  %-6s %-7s %12s %12s\n", "layer", "expert", "int8 bytes", "scale bytes");
  for (int l = 0; l < cfg.n_layers; ++l)
    for (int e = 0; e < cfg.n_experts; ++e) {
      uint64_t data = 0, scales = 0;
      int i = 0;
      models::for_each_tensor(cfg, [&](const models::TensorSpec& s) {
        if (s.layer == l && s.expert == e && s.is_linear()) {
          const auto t = v.tensor(i);
          data += t.data_bytes;
          if (t.scales) scales += static_cast<uint64_t>(t.shape[0]) * 4;
        }
        ++i;
      });
      std::printf("  %-6d %-7d %12llu %12llu\n", l, e, static_cast<unsigned long long>(data),
                  static_cast<unsigned long long>(scales));
    }
  std::printf("  file %.2f MiB, arena %.2f MiB\n", v.file_bytes() / 1048576.0,
              v.arena_bytes() / 1048576.0);
}

#if SMODP_HAVE_PROFILE
// Latency and activation frequency per expert, from the profiler over held-out demonstrations.
void expert_profile_table(const std::string& model, const std::string& data,
                          const std::string& annotations) {
  profile::SessionOptions so;
  so.model = model;
  so.max_chunks = 200;
  profile::Session s(so);
  profile::run_demos(s, data, annotations, 4, 200);
  const auto r = profile::build_report(s, s.arena_high_water());
  std::printf("  %-6s %-7s %9s %9s %10s %10s %7s\n", "layer", "expert", "act.ctx", "act.act",
              "us/call", "p99 us", "share");
  for (const auto& x : r["experts"])
    std::printf("  %-6d %-7d %9.3f %9.3f %10.1f %10.1f %6.1f%%\n", x["layer"].get<int>(),
                x["expert"].get<int>(), x["activation"]["context"].get<double>(),
                x["activation"]["action"].get<double>(), x["time_us"]["mean"].get<double>(),
                x["time_us"]["p99"].get<double>(), 100 * x["chunk_share"].get<double>());
  std::printf("  (smodp profile writes the full report, a trace and pictures)\n");
}
#endif

int demo(const DemoOptions& o) {
  const auto t0 = Clock::now();
  namespace fs = std::filesystem;
  const int horizon = models::load_config(o.config).horizon;
  if (o.n_exec > horizon)
    throw std::runtime_error("--n-exec must not exceed the " + o.config + " horizon (" +
                             std::to_string(horizon) + ")");
  fs::create_directories(o.out);
  const std::string data = o.out + "/data", heldout = o.out + "/heldout", run = o.out + "/train";
  const int n = 6;

  banner(1, n,
         "collecting scripted demonstrations (suite multi, " + std::to_string(o.demos) +
             " per task, " + std::to_string(o.image_size) + " px)");
  sim::CollectOptions co;
  co.suite = "multi";
  co.demos_per_task = o.demos;
  co.image_size = o.image_size;
  co.out_dir = data;
  co.tasks = o.tasks;
  co.seed = o.seed;
  auto cr = sim::collect(co);
  std::printf("  %d demos, %lld steps, %.1f s\n", cr.demos, static_cast<long long>(cr.steps),
              cr.seconds);
  co.out_dir = heldout;
  co.demos_per_task = o.heldout_demos;
  co.seed = o.seed + 7919;  // other motion noise, for the skill-accuracy check
  co.progress = false;
  sim::collect(co);

  char minutes_text[32];
  std::snprintf(minutes_text, sizeof(minutes_text), "%g", o.train_minutes);
  banner(2, n,
         "training config " + o.config + " (at most " + std::to_string(o.steps) + " steps or " +
             minutes_text + " minutes)");
  trainer::TrainOptions to;
  to.config = o.config;
  to.data = {data};
  to.annotations = data + "/annotations.json";
  to.out_dir = run;
  to.steps = o.steps;
  to.batch = o.batch;
  to.lr = 3e-4;
  to.seed = o.seed;
  to.save_every = 0;
  to.time_limit_s = o.train_minutes * 60.0;
  const auto ts = trainer::train(to);
  std::printf("  %lld steps in %.0f s, final loss %.4f (diffusion %.4f)\n",
              static_cast<long long>(ts.end_step), ts.seconds, ts.last.total, ts.last.diff);

  banner(3, n, "converting: float32 and int8 experts");
  const std::string ckpt = run + "/model.safetensors";
  auto ck = models::read_checkpoint(ckpt);
  ck.config.n_exec = o.n_exec;
  const std::string fp32 = o.out + "/policy_fp32.smodp", int8 = o.out + "/policy_int8.smodp";
  convert_to(ck, ckpt, converter::Quantize::kNone, run, fp32);
  convert_to(ck, ckpt, converter::Quantize::kExperts, run, int8);

  banner(4, n,
         "closed-loop evaluation, " + std::to_string(o.episodes) + " episodes per task, " +
             std::to_string(o.n_exec) + " actions per chunk before replanning");
  sim::EvalOptions eo;
  eo.suite = "multi";
  eo.episodes = o.episodes;
  eo.tasks = o.tasks;
  eo.seed = o.seed;
  eo.model = fp32;
  eo.fp32 = true;
  const auto r32 = sim::evaluate(eo);
  eo.model = int8;
  eo.fp32 = false;
  eo.contact_sheet = o.out + "/contact_sheet.png";
  const auto r8 = sim::evaluate(eo);
  std::ofstream(o.out + "/eval_fp32.json") << r32.to_json() << "\n";
  std::ofstream(o.out + "/eval_int8.json") << r8.to_json() << "\n";

  banner(5, n, "predicted-skill accuracy on held-out demonstrations");
  int samples = 0;
  const double acc = skill_accuracy(int8, heldout, heldout + "/annotations.json", 4, &samples);
  std::printf("  %.1f%% of %d observations\n", 100 * acc, samples);

  banner(6, n, "memory per expert (int8 model)");
  expert_memory_table(int8);
#if SMODP_HAVE_PROFILE
  expert_profile_table(int8, heldout, heldout + "/annotations.json");
#endif

  const double minutes = std::chrono::duration<double>(Clock::now() - t0).count() / 60.0;
  std::printf("\n== summary\n");
  std::printf("  success rate float32  %.3f (%d/%d)\n", r32.success_rate, r32.successes,
              r32.episodes);
  std::printf("  success rate int8     %.3f (%d/%d)\n", r8.success_rate, r8.successes, r8.episodes);
  std::printf("  policy latency        %.2f ms float32, %.2f ms int8 per chunk (median)\n",
              r32.act_ms_median, r8.act_ms_median);
  std::printf("  skill accuracy        %.1f%%\n", 100 * acc);
  std::printf("  wall time             %.1f min; outputs in %s\n", minutes, o.out.c_str());
  nlohmann::json j = {{"success_rate_fp32", r32.success_rate},
                      {"success_rate_int8", r8.success_rate},
                      {"skill_accuracy", acc},
                      {"train_steps", ts.end_step},
                      {"wall_minutes", minutes},
                      {"act_ms_fp32", r32.act_ms_median},
                      {"act_ms_int8", r8.act_ms_median},
                      {"n_exec", o.n_exec}};
  std::ofstream(o.out + "/summary.json") << j.dump(2) << "\n";
  return 0;
}

}  // namespace

int run_demo(int argc, char** argv) {
  CLI::App app{
      "The whole pipeline on the simulated robot: collect demonstrations, train, "
      "convert to int8, evaluate closed loop (float32 and int8 side by side), report "
      "the predicted-skill accuracy and the memory per expert.",
      "smodp demo"};
  DemoOptions o;
  bool quick = false;
  app.add_option("--out", o.out, "output directory")->capture_default_str();
  app.add_option("--config", o.config, "model config to train (tiny or edge)")
      ->capture_default_str();
  app.add_option("--demos", o.demos, "demonstrations per task")->capture_default_str();
  app.add_option("--steps", o.steps, "training steps at most")->capture_default_str();
  app.add_option("--train-minutes", o.train_minutes, "training time at most")
      ->capture_default_str();
  app.add_option("--batch", o.batch, "training batch")->capture_default_str();
  app.add_option("--episodes", o.episodes, "evaluation episodes per task")->capture_default_str();
  app.add_option("--n-exec", o.n_exec,
                 "actions executed per chunk before replanning, stored in the converted models")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--tasks", o.tasks, "task indices of the multi suite (default: all)");
  app.add_option("--seed", o.seed, "seed")->capture_default_str();
  app.add_flag("--quick", quick, "a minute-long run that checks everything connects (tiny model)");
  CLI11_PARSE(app, argc, argv);
  if (quick) {
    o.config = "tiny", o.demos = 2, o.heldout_demos = 1, o.steps = 20, o.batch = 8;
    o.episodes = 1, o.train_minutes = 2;
    if (o.tasks.empty()) o.tasks = {0, 1};
  }
  try {
    return demo(o);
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
