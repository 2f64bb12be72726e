#include "smodp/trainer/train.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "loss_log.h"
#include "smodp/models/atomic_file.h"
#include "smodp/models/checkpoint.h"
#include "smodp/models/config_json.h"
#include "smodp/trainer/sampler.h"
#include "smodp/trainer/train_state.h"

namespace smodp::trainer {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) {
  g_stop = 1;
}

// Stops at the next step boundary on SIGINT/SIGTERM (and saves), restoring the old handlers.
class StopOnSignal {
 public:
  StopOnSignal() {
    g_stop = 0;
    old_int_ = std::signal(SIGINT, on_signal);
    old_term_ = std::signal(SIGTERM, on_signal);
  }
  ~StopOnSignal() {
    std::signal(SIGINT, old_int_);
    std::signal(SIGTERM, old_term_);
  }

 private:
  void (*old_int_)(int);
  void (*old_term_)(int);
};

// The task and skill tables the converter puts into the .smodp file, in the JSON its --tasks
// and --skills options read. Task names are the demo files' stems, made unique.
std::pair<std::string, std::string> table_json(const TrainingSet& set) {
  nlohmann::json tasks = nlohmann::json::array(), skills = nlohmann::json::array();
  std::set<std::string> used;
  for (size_t i = 0; i < set.tasks.size(); ++i) {
    std::string stem;
    for (size_t d = 0; d < set.demos.size() && stem.empty(); ++d)
      if (set.demo_task[d] == static_cast<int>(i)) stem = set.demos[d].file_stem;
    std::string name = stem;
    for (int k = 2; !used.insert(name).second; ++k) name = stem + "_" + std::to_string(k);
    tasks.push_back(
        {{"name", name}, {"instruction", set.tasks[i]}, {"embedding", set.task_embedding[i]}});
  }
  for (size_t i = 0; i < set.labels.size(); ++i)
    skills.push_back({{"label", set.labels[i]}, {"embedding", set.label_unit[i]}});
  return {tasks.dump(), skills.dump()};
}

class Progress {
 public:
  Progress(bool on, int64_t total) : on_(on), tty_(isatty(2)), total_(total) {}
  void update(int64_t step, const LossTerms& l, double lr, double sps, double eta, bool force) {
    if (!on_) return;
    const auto now = Clock::now();
    const bool due = tty_ ? now - last_ > std::chrono::milliseconds(200)
                          : step % std::max<int64_t>(1, total_ / 20) == 0;
    if (!due && !force) return;
    last_ = now;
    const int width = 24;
    const int fill = static_cast<int>(width * step / std::max<int64_t>(total_, 1));
    std::string bar(fill, '#');
    bar.resize(width, '.');
    std::fprintf(stderr,
                 "%s[%s] %lld/%lld loss %.4f (diff %.4f lb %.4f inter %.4f intra %.4f) "
                 "lr %.2e %.1f samples/s eta %.0fs%s",
                 tty_ ? "\r" : "", bar.c_str(), static_cast<long long>(step),
                 static_cast<long long>(total_), l.total, l.diff, l.lb, l.inter, l.intra, lr, sps,
                 eta, tty_ ? "\x1b[K" : "\n");
    std::fflush(stderr);
  }
  void finish() {
    if (on_ && tty_) std::fprintf(stderr, "\n");
  }

 private:
  bool on_, tty_;
  int64_t total_;
  Clock::time_point last_{};
};

// One warning per skipped demo (the first 20; a large dataset with many broken episodes
// should not bury the progress bar), then the count.
void report_skipped(const std::vector<std::string>& skipped) {
  const size_t shown = std::min<size_t>(skipped.size(), 20);
  for (size_t i = 0; i < shown; ++i)
    std::fprintf(stderr, "train: warning: skipped %s\n", skipped[i].c_str());
  if (skipped.size() > shown)
    std::fprintf(stderr, "train: warning: ... and %zu more\n", skipped.size() - shown);
  if (!skipped.empty())
    std::fprintf(stderr, "train: skipped %zu bad demonstrations (--skip-bad-demos)\n",
                 skipped.size());
}

}  // namespace

TrainSummary train(const TrainOptions& o) {
  if (o.out_dir.empty()) throw std::invalid_argument("train: an output directory is required");
  if (o.steps < 1) throw std::invalid_argument("train: --steps must be at least 1");
  if (o.batch < 1) throw std::invalid_argument("train: --batch must be at least 1");
  const models::ModelConfig cfg = models::load_config(o.config);

  const auto files = expand_data_paths(o.data);
  std::vector<std::string> skipped;
  std::vector<Demo> demos = read_demos(files, o.data_options, &cfg, &skipped);
  const AnnotationSet annotations = AnnotationSet::load(o.annotations);
  const EmbeddingTable embeddings = o.embeddings.empty()
                                        ? EmbeddingTable(cfg.text_dim)
                                        : EmbeddingTable::load(o.embeddings, cfg.text_dim);
  const TrainingSet set =
      build_training_set(std::move(demos), annotations, embeddings, o.end_tolerance_s,
                         o.data_options.skip_bad_demos ? &skipped : nullptr);
  report_skipped(skipped);
  std::fprintf(stderr,
               "train: %zu demos (%lld steps) from %zu files, %zu tasks, %zu skill labels\n",
               set.demos.size(), static_cast<long long>(set.total_steps()), files.size(),
               set.tasks.size(), set.labels.size());

  fs::create_directories(o.out_dir);
  TrainState st;
  if (o.resume && has_train_state(o.out_dir)) {
    st = load_train_state(o.out_dir, cfg);
    if (st.seed != o.seed || st.batch != o.batch || st.freeze != o.freeze)
      throw std::runtime_error(o.out_dir + ": the run being resumed used seed " +
                               std::to_string(st.seed) + ", batch " + std::to_string(st.batch) +
                               ", freeze " + to_string(st.freeze) +
                               "; resume with the same values");
    std::fprintf(stderr, "train: resuming %s at step %lld\n", o.out_dir.c_str(),
                 static_cast<long long>(st.step));
  } else {
    if (o.resume)
      std::fprintf(stderr, "train: nothing to resume in %s, starting fresh\n", o.out_dir.c_str());
    std::string stats = o.stats;
    if (stats == "auto") stats = o.init_from.empty() ? "data" : "checkpoint";
    if (stats != "data" && stats != "checkpoint")
      throw std::invalid_argument("train: --stats must be data, checkpoint or auto");
    if (stats == "checkpoint" && o.init_from.empty())
      throw std::invalid_argument("train: --stats checkpoint needs --init-from");
    if (!o.init_from.empty()) {
      // Fine-tuning may change the loss settings, the prediction target and n_exec, never the
      // network.
      models::Checkpoint init = models::read_checkpoint(o.init_from);
      // goal_film may be added: its zero ctx.film leaves the checkpoint's function unchanged.
      const bool add_film = cfg.goal_film && !init.config.goal_film;
      if (add_film) init.config.goal_film = true;
      if (!models::same_network(init.config, cfg)) {
        throw std::invalid_argument("train: --init-from " + o.init_from + " holds a '" +
                                    init.config.name +
                                    "' network that differs from --config's beyond the loss "
                                    "settings, prediction, n_exec and adding goal_film "
                                    "(docs/data.md)");
      }
      if (add_film) {
        const size_t D = static_cast<size_t>(cfg.d_model);
        init.tensors["ctx.film.weight"].assign(D * static_cast<size_t>(cfg.text_dim), 0.0f);
        init.tensors["ctx.film.bias"].assign(D, 0.0f);
        std::fprintf(stderr, "train: goal_film added, ctx.film starts at zero\n");
      }
      st.params = std::move(init.tensors);
      std::fprintf(stderr, "train: initialised from %s\n", o.init_from.c_str());
    } else {
      st.params = models::init_checkpoint(cfg, o.seed).tensors;
    }
    if (stats == "data") write_stats(compute_stats(set, o.stat_frames), &st.params);
    st.ema = st.params;
    st.seed = o.seed;
    st.batch = o.batch;
    st.freeze = o.freeze;
  }
  const auto [tasks_json, skills_json] = table_json(set);
  st.metadata = {{"smodp.tasks", tasks_json}, {"smodp.skills", skills_json}};
  models::write_file_atomic((fs::path(o.out_dir) / "tasks.json").string(), tasks_json.data(),
                            tasks_json.size());
  models::write_file_atomic((fs::path(o.out_dir) / "skills.json").string(), skills_json.data(),
                            skills_json.size());

  AdamW opt(cfg, o.freeze, o.adamw);
  if (!st.adam_m.empty()) {
    for (const auto& n : opt.trainable()) {
      if (!st.adam_m.count(n)) throw std::runtime_error("optimizer state has no moments for " + n);
      opt.m()[n] = st.adam_m[n];
      opt.v()[n] = st.adam_v[n];
    }
  }
  opt.set_steps(st.step);
  Ema ema(st.ema, o.ema_decay, opt.trainable());
  std::fprintf(stderr, "train: config %s, %lld trainable of %lld parameters (freeze %s)\n",
               cfg.name, static_cast<long long>(opt.trainable_parameters()),
               static_cast<long long>(opt.total_parameters()), to_string(o.freeze));

  LrSchedule sched;
  sched.peak = o.lr;
  sched.min_lr = o.min_lr;
  sched.warmup = o.warmup >= 0 ? o.warmup : std::min<int64_t>(500, o.steps / 10);
  sched.total = o.steps;

  Sampler sampler(set, cfg, read_stats(st.params), o.seed, o.sampling);
  TrainModel model(cfg);
  LossLog log((fs::path(o.out_dir) / "losses.csv").string(), o.resume, st.step);
  const std::string png = (fs::path(o.out_dir) / "loss_curve.png").string();

  TrainSummary sum;
  sum.skipped = skipped;
  sum.start_step = st.step;
  sum.trainable_parameters = opt.trainable_parameters();
  sum.total_parameters = opt.total_parameters();
  const auto t0 = Clock::now();
  const double elapsed0 = st.elapsed_s;
  const auto seconds = [&] { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  auto save = [&] {
    st.adam_m = opt.m();
    st.adam_v = opt.v();
    st.ema = ema.weights();
    st.elapsed_s = elapsed0 + seconds();
    save_train_state(o.out_dir, cfg, st, o.export_ema);
    plot_losses(log.rows(), png);
  };

  StopOnSignal signals;
  Progress progress(o.progress, o.steps);
  Batch batch;
  TensorMap grads;
  bool stopped = false;
  while (st.step < o.steps) {
    if (g_stop || (o.time_limit_s > 0 && seconds() >= o.time_limit_s)) {
      stopped = true;
      break;
    }
    const int64_t k = st.step;
    const double lr = sched.at(k);
    sampler.sample(k, o.batch, &batch);
    const LossTerms l = model.forward_backward(st.params, batch, &grads, o.threads);
    if (!std::isfinite(l.total))
      throw std::runtime_error("train: the loss is not finite at step " + std::to_string(k + 1) +
                               " (lower --lr?); the last checkpoint in " + o.out_dir + " is kept");
    clip_grad_norm(&grads, opt.trainable(), o.clip);
    opt.step(&st.params, grads, lr);
    ema.update(st.params, opt.steps());
    st.step = k + 1;
    sum.last = l;
    log.append({st.step, l, lr, elapsed0 + seconds()});
    const double s = seconds();
    const double sps = s > 0 ? (st.step - sum.start_step) * o.batch / s : 0;
    const double eta = sps > 0 ? (o.steps - st.step) * o.batch / sps : 0;
    progress.update(st.step, l, lr, sps, eta, st.step == o.steps);
    if (o.save_every > 0 && st.step % o.save_every == 0 && st.step < o.steps) save();
  }
  progress.finish();
  save();
  sum.end_step = st.step;
  sum.completed = st.step >= o.steps;
  sum.seconds = seconds();
  if (stopped)
    std::fprintf(stderr, "train: stopped at step %lld (%s); continue with --resume\n",
                 static_cast<long long>(st.step), g_stop ? "signal" : "time limit");
  std::fprintf(stderr, "train: wrote %s (%s for smodp convert, with tasks.json and skills.json)\n",
               o.out_dir.c_str(), kModelFile);
  return sum;
}

}  // namespace smodp::trainer
