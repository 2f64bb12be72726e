// `smodp demo --from-scratch`: the whole pipeline from nothing — demonstrations, training,
// int8 conversion, closed-loop evaluation of the float32 and int8 models side by side, the
// predicted-skill accuracy, and where the model's memory goes per expert.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "demo.h"
#if SMODP_HAVE_DEMO
#include "demo_common.h"
#include "smodp/converter/convert.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/sdk/policy_runner.h"
#include "smodp/sim/collect.h"
#include "smodp/sim/eval.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/data.h"
#include "smodp/trainer/train.h"
#if SMODP_HAVE_PROFILE
#include "../profile/profile.h"
#endif

namespace smodp::cli::demo {
namespace {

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
void convert_run(const models::Checkpoint& ck, const std::string& ckpt_path, converter::Quantize q,
                 const std::string& run_dir, const std::string& out) {
  convert_to(ck, std::filesystem::path(ckpt_path).filename().string(), q,
             converter::load_tasks_file(run_dir + "/tasks.json", ck.config.text_dim),
             converter::load_skills_file(run_dir + "/skills.json", ck.config.text_dim), out);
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
  print_expert_profile(profile::build_report(s, s.arena_high_water()));
  std::printf("  (smodp profile writes the full report, a trace and pictures)\n");
}
#endif

int from_scratch_stages(const ScratchOptions& o, Stages& stages) {
  namespace fs = std::filesystem;
  const int horizon = models::load_config(o.config).horizon;
  if (o.n_exec > horizon)
    throw std::runtime_error("--n-exec must not exceed the " + o.config + " horizon (" +
                             std::to_string(horizon) + ")");
  fs::create_directories(o.out);
  const std::string data = o.out + "/data", heldout = o.out + "/heldout", run = o.out + "/train";
  stages.begin("collecting scripted demonstrations (suite multi, " + std::to_string(o.demos) +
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
  stages.begin("training config " + o.config + " (at most " + std::to_string(o.steps) +
               " steps or " + minutes_text + " minutes)");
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

  stages.begin("converting: float32 and int8 experts");
  const std::string ckpt = run + "/model.safetensors";
  auto ck = models::read_checkpoint(ckpt);
  ck.config.n_exec = o.n_exec;
  const std::string fp32 = o.out + "/policy_fp32.smodp", int8 = o.out + "/policy_int8.smodp";
  convert_run(ck, ckpt, converter::Quantize::kNone, run, fp32);
  convert_run(ck, ckpt, converter::Quantize::kExperts, run, int8);

  stages.begin("closed-loop evaluation, " + std::to_string(o.episodes) + " episodes per task, " +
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

  stages.begin("predicted-skill accuracy on held-out demonstrations");
  int samples = 0;
  const double acc = skill_accuracy(int8, heldout, heldout + "/annotations.json", 4, &samples);
  std::printf("  %.1f%% of %d observations\n", 100 * acc, samples);

  stages.begin("memory per expert (int8 model)");
  expert_memory_table(int8);
#if SMODP_HAVE_PROFILE
  expert_profile_table(int8, heldout, heldout + "/annotations.json");
#endif

  stages.finish();
  const double minutes = stages.minutes();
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

int from_scratch(const ScratchOptions& o) {
  Stages stages(6);
  try {
    return from_scratch_stages(o, stages);
  } catch (const std::exception& e) {
    const std::string where = stages.current();
    throw std::runtime_error(where.empty() ? e.what() : "stage " + where + ": " + e.what());
  }
}

}  // namespace smodp::cli::demo
#endif
