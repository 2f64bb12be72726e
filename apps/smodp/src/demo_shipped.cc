// `smodp demo` (default): what the SDK does with a trained policy, starting from the shipped
// `edge` model. Closed loop on `multi` (int8 and float32), the paper's few-shot transfer
// (a few demonstrations per `ood` task, only the skill predictor and the routers trained, the
// experts frozen) against the same model zero-shot, and the deployed model's per-expert
// profile; one summary table beside the seed paper's figures.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "demo.h"
#if SMODP_HAVE_DEMO
#include "demo_common.h"
#include "smodp/converter/to_checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/models/tensors.h"
#include "smodp/runtime/model_file.h"
#include "smodp/runtime/tools.h"
#include "smodp/sim/collect.h"
#include "smodp/sim/eval.h"
#include "smodp/sim/tasks.h"
#include "smodp/trainer/train.h"
#if SMODP_HAVE_PROFILE
#include "../profile/profile.h"
#endif

namespace smodp::cli::demo {
namespace {

namespace fs = std::filesystem;

// The seed paper's figures on LIBERO (a different benchmark: 90 tasks, a 400M-parameter
// policy on a GPU), quoted beside this simulator's.
constexpr double kPaperLibero90 = 0.969;
double paper_transfer(int demos) {  // LIBERO-10, frozen experts
  return demos == 1 ? 0.52 : demos == 5 ? 0.765 : demos == 10 ? 0.84 : -1.0;
}

std::string rate(const sim::EvalResult& r) {
  char b[64];
  std::snprintf(b, sizeof b, "%.1f %% (%d/%d)", 100 * r.success_rate, r.successes, r.episodes);
  return b;
}

sim::EvalResult evaluate(const std::string& model, const std::string& suite, int episodes,
                         const std::vector<int>& tasks, bool fp32, uint64_t seed,
                         const std::string& sheet, const std::string& json_out) {
  sim::EvalOptions eo;
  eo.model = model;
  eo.suite = suite;
  eo.episodes = episodes;
  eo.tasks = tasks;
  eo.fp32 = fp32;
  eo.seed = seed;
  eo.contact_sheet = sheet;
  auto r = sim::evaluate(eo);
  std::ofstream(json_out) << r.to_json() << "\n";
  std::printf("  %-9s %s, %.2f ms per chunk (median), %.0f s\n", fp32 ? "float32" : "int8",
              rate(r).c_str(), r.act_ms_median, r.seconds);
  return r;
}

struct Base {
  models::Checkpoint ck;  // the shipped weights as float32
  std::vector<converter::SkillEntry> skills;
  std::string int8, fp32;
  uint64_t file_bytes = 0, arena_bytes = 0;
};

// The shipped model, and the same weights as a float32 checkpoint and a float32 model file.
Base open_base(const std::string& model, const std::string& dir) {
  runtime::ModelFile file;
  if (const auto s = runtime::ModelFile::open(model.c_str(), &file); !s.ok())
    throw std::runtime_error(s.message);
  Base b;
  b.int8 = model;
  b.fp32 = dir + "/shipped_fp32.smodp";
  b.ck = converter::checkpoint_from_model(file.view());
  b.skills = converter::skill_table(file.view());
  b.file_bytes = file.view().file_bytes();
  b.arena_bytes = file.view().arena_bytes();
  const auto& c = b.ck.config;
  std::printf(
      "  %s: config %s, %.2fM parameters, %d layers x %d experts (top-%d), %d tasks, "
      "%zu skills, %d actions per chunk executed\n",
      model.c_str(), c.name, models::parameter_count(c) / 1e6, c.n_layers, c.n_experts, c.top_k,
      file.view().task_count(), b.skills.size(), c.n_exec);
  fs::create_directories(dir);
  models::write_checkpoint(b.ck, dir + "/shipped.safetensors");
  models::save_config(c, dir + "/shipped_config.json");  // the trainer's --config
  convert_to(b.ck, fs::path(model).filename().string(), converter::Quantize::kNone,
             converter::task_table(file.view()), b.skills, b.fp32);
  return b;
}

std::string collect_ood(const ShippedOptions& o, const std::vector<int>& tasks,
                        const std::string& dir) {
  const std::string stamp = "ood demos " + std::to_string(o.transfer_demos) + " tasks " +
                            std::to_string(tasks.size()) + " seed " + std::to_string(o.seed + 17);
  if (done(dir, stamp)) {
    std::printf("  reusing %s (collected by an earlier run with the same options)\n", dir.c_str());
    return dir;
  }
  sim::CollectOptions co;
  co.suite = "ood";
  co.demos_per_task = o.transfer_demos;
  co.image_size = 64;
  co.out_dir = dir;
  co.tasks = tasks;
  co.seed = o.seed + 17;  // other motion noise than any multi demonstration
  const auto r = sim::collect(co);
  std::printf("  %d demos, %lld steps, %.1f s\n", r.demos, static_cast<long long>(r.steps),
              r.seconds);
  mark_done(dir, stamp);
  return dir;
}

struct Transfer {
  int64_t start = 0, steps = 0, trainable = 0, total = 0;
  double seconds = 0, diffusion = 0;
  bool reused = false;
};

Transfer train_transfer(const ShippedOptions& o, const std::string& base_dir,
                        const std::string& data, const std::string& run) {
  const std::string base_ckpt = base_dir + "/shipped.safetensors";
  const std::string stamp = "transfer steps " + std::to_string(o.transfer_steps) + " batch " +
                            std::to_string(o.batch) + " seed " + std::to_string(o.seed) + " " +
                            std::to_string(o.transfer_demos) + " demos";
  Transfer t;
  if (done(run, stamp) && fs::exists(run + "/model.safetensors")) {
    std::printf(
        "  reusing %s/model.safetensors (trained by an earlier run with the same "
        "options)\n",
        run.c_str());
    t.reused = true;
    return t;
  }
  // A run stopped by its time limit continues where it stopped (same options, same data).
  const bool resume = done(run, "partial " + stamp) && fs::exists(run + "/checkpoint.safetensors");
  if (resume) std::printf("  resuming %s: an earlier run stopped at its time limit\n", run.c_str());
  trainer::TrainOptions to;
  to.resume = resume;
  to.config = base_dir + "/shipped_config.json";
  to.data = {data};
  to.annotations = data + "/annotations.json";
  to.out_dir = run;
  to.init_from = base_ckpt;
  to.freeze = trainer::FreezeMode::kExperts;
  to.steps = o.transfer_steps;
  to.batch = o.batch;
  to.lr = 3e-4;
  to.seed = o.seed;
  to.save_every = 0;
  to.time_limit_s = o.transfer_minutes * 60.0;
  const auto r = trainer::train(to);
  t.steps = r.end_step;
  t.start = r.start_step;
  t.seconds = r.seconds;
  t.diffusion = r.last.diff;
  t.trainable = r.trainable_parameters;
  t.total = r.total_parameters;
  std::printf(
      "  steps %lld -> %lld in %.0f s, %lld of %lld parameters trained (%.1f %%), "
      "diffusion loss %.4f\n",
      static_cast<long long>(t.start), static_cast<long long>(t.steps), t.seconds, static_cast<long long>(t.trainable),
      static_cast<long long>(t.total), 100.0 * t.trainable / std::max<int64_t>(1, t.total),
      t.diffusion);
  mark_done(run, r.completed ? stamp : "partial " + stamp);
  if (!r.completed)
    std::printf(
        "  stopped by the %.0f-minute limit before %lld steps: the transfer figures "
        "below are for a shorter training (rerun the demo to continue it)\n",
        o.transfer_minutes, static_cast<long long>(o.transfer_steps));
  return t;
}

#if SMODP_HAVE_PROFILE
// The deployed model under the profiler on closed-loop multi episodes: per-expert latency and
// memory, and which experts each (annotated) skill's chunks used.
nlohmann::ordered_json profile_model(const ShippedOptions& o, const std::string& model,
                                     const std::string& dir, std::vector<std::string>* pictures) {
  profile::SessionOptions so;
  so.model = model;
  so.max_chunks = 1000;
  profile::Session s(so);
  const int limit = o.quick ? 20 : 1000;
  profile::run_sim(s, "multi", o.profile_episodes, limit, o.seed);
  auto report = profile::write_report_files(s, dir, pictures);
  print_expert_profile(report);
  std::printf("  full report: %s/profile.json (smodp profile prints it as tables)\n", dir.c_str());
  return report;
}
#endif

void print_summary(const ShippedOptions& o, const Base& b, const sim::EvalResult& m8,
                   const sim::EvalResult& m32, const sim::EvalResult& zero,
                   const sim::EvalResult& tr, const Transfer& t, double peak_rss, double minutes,
                   const std::string& pictures) {
  const auto pct = [](double x) {
    char s[32];
    std::snprintf(s, sizeof s, "%.1f %%", 100 * x);
    return std::string(s);
  };
  const double paper_tr = paper_transfer(o.transfer_demos);
  std::printf(
      "\n== summary (this simulator; the paper's figures are LIBERO, a different "
      "benchmark, with a 400M-parameter policy)\n");
  const std::string multi = "multi (" + std::to_string(m8.tasks.size()) + " tasks), shipped int8";
  const std::string ood = "ood (" + std::to_string(zero.tasks.size()) + " new tasks), zero-shot";
  std::printf("  %-48s %-22s %s\n", "", "this run", "paper");
  std::printf("  %-48s %-22s %s\n", multi.c_str(), rate(m8).c_str(),
              ("LIBERO-90 " + pct(kPaperLibero90)).c_str());
  std::printf("  %-48s %-22s\n", "multi, the same weights in float32", rate(m32).c_str());
  std::printf("  %-48s %-22s\n", ood.c_str(), rate(zero).c_str());
  const std::string label =
      "ood, transfer: " + std::to_string(o.transfer_demos) + " demos/task, experts frozen";
  std::printf("  %-48s %-22s %s\n", label.c_str(), rate(tr).c_str(),
              paper_tr > 0 ? ("LIBERO-10 " + pct(paper_tr)).c_str() : "");
  char gain[48];
  std::snprintf(gain, sizeof gain, "%+.1f points", 100 * (tr.success_rate - zero.success_rate));
  std::printf("  %-48s %-22s\n", "transfer gain over zero-shot", gain);
  char lat[64];
  std::snprintf(lat, sizeof lat, "%.2f ms int8, %.2f ms fp32", m8.act_ms_median, m32.act_ms_median);
  std::printf("  %-48s %s\n", "policy latency per chunk (median, closed loop)", lat);
  std::printf("  %-48s file %.2f MiB, arena %.2f MiB, process peak %.0f MiB\n", "memory",
              b.file_bytes / 1048576.0, b.arena_bytes / 1048576.0, peak_rss / 1048576.0);
  if (t.reused)
    std::printf("  %-48s %s\n", "transfer training", "reused from an earlier run in --out");
  else
    std::printf("  %-48s %lld steps, %.0f s, %.1f %% of the parameters\n", "transfer training",
                static_cast<long long>(t.steps), t.seconds,
                100.0 * t.trainable / std::max<int64_t>(1, t.total));
  std::printf("  %-48s %s\n", "pictures", pictures.c_str());
  std::printf("  %-48s %.1f min; outputs in %s\n", "wall time", minutes, o.out.c_str());
}

int shipped_stages(const ShippedOptions& o, Stages& stages);

}  // namespace

int shipped(const ShippedOptions& o) {
  Stages stages(6);
  try {
    return shipped_stages(o, stages);
  } catch (const std::exception& e) {
    const std::string where = stages.current();
    throw std::runtime_error(where.empty() ? e.what() : "stage " + where + ": " + e.what());
  }
}

namespace {

int shipped_stages(const ShippedOptions& o, Stages& stages) {
  if (o.model.empty())
    throw std::runtime_error(
        "the shipped model targets/sim/policies/edge_multi.smodp was not found; run from the "
        "repository's root or give --model");
  const std::vector<int> multi_tasks = o.quick ? std::vector<int>{0, 1} : std::vector<int>{};
  const std::vector<int> ood_tasks = o.quick ? std::vector<int>{0, 1} : std::vector<int>{};
  const int ood_count = o.quick ? 2 : static_cast<int>(sim::make_suite("ood").tasks.size());
  // Rates measured on the 2-core development machine (docs/results.md): about 0.7 s per
  // closed-loop episode with 2 workers, 2.2 training steps per second of batch 32.
  const double est_min =
      (30 + 0.7 * (2 * o.episodes * (o.quick ? 2 : 20) + 2 * o.transfer_episodes * ood_count) +
       o.transfer_steps * o.batch / 32.0 / 2.2 + 20 * o.profile_episodes) /
      60.0;
  std::printf(
      "smodp demo: the shipped model closed loop, few-shot transfer to new tasks, and "
      "its profile; about %.0f minutes on 2 cores (stages reuse what %s already "
      "holds)\n",
      std::max(1.0, est_min), o.out.c_str());
  const std::string base_dir = o.out + "/shipped", tr_dir = o.out + "/transfer";

  stages.begin("the shipped model, and its weights as a float32 checkpoint");
  const Base b = open_base(o.model, base_dir);

  stages.begin("closed loop on multi, " + std::to_string(o.episodes) + " episode(s) per task");
  const auto m8 = evaluate(b.int8, "multi", o.episodes, multi_tasks, false, o.seed,
                           o.out + "/contact_sheet_multi.png", o.out + "/eval_multi_int8.json");
  const auto m32 = evaluate(b.fp32, "multi", o.episodes, multi_tasks, true, o.seed, "",
                            o.out + "/eval_multi_fp32.json");

  stages.begin("few-shot data: " + std::to_string(o.transfer_demos) +
               " demonstration(s) of each of " + std::to_string(ood_count) +
               " ood tasks (object-receptacle pairs the model never saw)");
  const std::string data = collect_ood(o, ood_tasks, tr_dir + "/data");

  stages.begin(
      "transfer: the skill predictor and routers trained from the shipped weights, "
      "experts frozen (at most " +
      std::to_string(o.transfer_steps) + " steps)");
  const std::string run = tr_dir + "/train";
  const Transfer t = train_transfer(o, base_dir, data, run);
  auto tck = models::read_checkpoint(run + "/model.safetensors");
  tck.config.n_exec = b.ck.config.n_exec;
  const std::string tr_model = tr_dir + "/transfer_int8.smodp";
  const std::string zero_model = tr_dir + "/zero_shot_int8.smodp";
  convert_to(tck, "model.safetensors", converter::Quantize::kExperts,
             converter::load_tasks_file(run + "/tasks.json", tck.config.text_dim),
             converter::load_skills_file(run + "/skills.json", tck.config.text_dim), tr_model);
  // Zero-shot: the shipped weights unchanged, with the new tasks' instructions in the table.
  convert_to(b.ck, "shipped.safetensors", converter::Quantize::kExperts,
             converter::load_tasks_file(data + "/tasks.json", b.ck.config.text_dim), b.skills,
             zero_model);

  stages.begin("closed loop on ood, " + std::to_string(o.transfer_episodes) +
               " episode(s) per task: zero-shot, then transferred");
  const auto zero = evaluate(zero_model, "ood", o.transfer_episodes, ood_tasks, false, o.seed, "",
                             tr_dir + "/eval_zero_shot.json");
  const auto tr = evaluate(tr_model, "ood", o.transfer_episodes, ood_tasks, false, o.seed,
                           o.out + "/contact_sheet_ood.png", tr_dir + "/eval_transfer.json");

  stages.begin("profile of the deployed int8 model on multi (per expert, per skill)");
  expert_memory_table(b.int8);
  std::string pictures = "contact_sheet_multi.png, contact_sheet_ood.png";
#if SMODP_HAVE_PROFILE
  std::vector<std::string> drawn;
  profile_model(o, b.int8, o.out + "/profile", &drawn);
  for (const auto& p : drawn) pictures += ", profile/" + p;
#endif
  stages.finish();
  const double peak = static_cast<double>(runtime::process_memory().peak_rss);
  print_summary(o, b, m8, m32, zero, tr, t, peak, stages.minutes(), pictures);

  nlohmann::ordered_json stage_times = nlohmann::ordered_json::object();
  for (const auto& [what, s] : stages.times()) stage_times[what] = s;
  nlohmann::ordered_json j = {
      {"multi_int8", {{"success_rate", m8.success_rate}, {"episodes", m8.episodes}}},
      {"multi_fp32", {{"success_rate", m32.success_rate}, {"episodes", m32.episodes}}},
      {"ood_zero_shot", {{"success_rate", zero.success_rate}, {"episodes", zero.episodes}}},
      {"ood_transfer",
       {{"success_rate", tr.success_rate},
        {"episodes", tr.episodes},
        {"demos_per_task", o.transfer_demos},
        {"train_steps", t.steps},
        {"reused", t.reused}}},
      {"transfer_gain", tr.success_rate - zero.success_rate},
      {"act_ms_int8", m8.act_ms_median},
      {"act_ms_fp32", m32.act_ms_median},
      {"model_file_bytes", b.file_bytes},
      {"arena_bytes", b.arena_bytes},
      {"peak_rss_bytes", peak},
      {"paper",
       {{"benchmark", "LIBERO (not this simulator)"},
        {"libero90", kPaperLibero90},
        {"libero10_transfer", paper_transfer(o.transfer_demos)}}},
      {"wall_minutes", stages.minutes()},
      {"stage_seconds", stage_times}};
  std::ofstream(o.out + "/summary.json") << j.dump(2) << "\n";
  return 0;
}

}  // namespace

std::string find_shipped_model(const char* argv0) {
  const fs::path rel = "targets/sim/policies/edge_multi.smodp";
  if (fs::exists(rel)) return rel.string();
  std::error_code ec;
  const fs::path exe = fs::canonical("/proc/self/exe", ec);
  const fs::path from = ec ? fs::path(argv0 ? argv0 : "") : exe;
  for (fs::path dir = from.parent_path(); !dir.empty() && dir != dir.root_path();
       dir = dir.parent_path()) {
    if (fs::exists(dir / rel)) return (dir / rel).string();
    const fs::path installed = dir / "share/smodp/policies/edge_multi.smodp";
    if (fs::exists(installed)) return installed.string();
  }
  return "";
}

}  // namespace smodp::cli::demo
#endif
