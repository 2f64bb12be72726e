#include <CLI/CLI.hpp>
#include <cstdio>

// The trainer is optional (SMODP_BUILD_TRAINER); its headers are visible only when linked.
#if __has_include("smodp/trainer/train.h")
#include "smodp/trainer/train.h"
#define SMODP_HAVE_TRAINER 1
#endif

namespace smodp::cli {

#ifndef SMODP_HAVE_TRAINER
int run_train(int, char**) {
  std::fprintf(stderr, "smodp train: this build has no trainer (SMODP_BUILD_TRAINER=OFF)\n");
  return 2;
}
#else

int run_train(int argc, char** argv) {
  CLI::App app{
      "Train an SMoDP policy from HDF5 demonstrations (LIBERO or ALOHA layout) and skill "
      "annotations (docs/data.md). Writes OUT/model.safetensors (for smodp convert), "
      "the resumable OUT/checkpoint.safetensors + OUT/optimizer.safetensors, "
      "OUT/losses.csv and OUT/loss_curve.png.",
      "smodp train"};
  trainer::TrainOptions o;
  std::string freeze = "none", views, proprio;
  bool no_ema = false, no_augment = false, quiet = false;
  app.add_option("--config,-c", o.config, "built-in config name or JSON file")->required();
  app.add_option("--data", o.data, "HDF5 files and/or directories of *.hdf5")
      ->required()
      ->expected(1, -1);
  app.add_option("--annotations", o.annotations, "skill annotation JSON")->required();
  app.add_option("--embeddings", o.embeddings,
                 "label -> vector table (JSON or safetensors); default: built-in lexical encoder");
  app.add_option("--steps", o.steps, "optimiser steps")->capture_default_str();
  app.add_option("--batch", o.batch, "batch size")->capture_default_str();
  app.add_option("--out,-o", o.out_dir, "output directory")->required();
  app.add_option("--lr", o.lr, "peak learning rate")->capture_default_str();
  app.add_option("--min-lr", o.min_lr, "learning rate at the end of the cosine")
      ->capture_default_str();
  app.add_option("--warmup", o.warmup, "warmup steps (default min(500, steps/10))");
  app.add_option("--weight-decay", o.adamw.weight_decay, "AdamW decoupled weight decay")
      ->capture_default_str();
  app.add_option("--clip", o.clip, "global gradient-norm clip (0: off)")->capture_default_str();
  app.add_option("--ema-decay", o.ema_decay, "EMA decay")->capture_default_str();
  app.add_flag("--no-ema", no_ema, "export the raw instead of the EMA weights");
  app.add_option("--seed", o.seed, "seed of init, sampling, noise and augmentation")
      ->capture_default_str();
  app.add_option("--freeze", freeze,
                 "none; experts (train only the skill predictor and routers); or vision "
                 "(keep the image encoder of --init-from, e.g. one from scripts/vision_probe.py "
                 "--save, and train the rest)")
      ->capture_default_str();
  app.add_option("--init-from", o.init_from, "start from this checkpoint's weights");
  app.add_option("--stats", o.stats,
                 "normalisation statistics from: data, checkpoint (--init-from's), auto")
      ->capture_default_str();
  app.add_flag("--resume", o.resume, "continue the run in --out from its last checkpoint");
  app.add_option("--save-every", o.save_every, "checkpoint every N steps (0: only at the end)")
      ->capture_default_str();
  app.add_option("--threads", o.threads, "worker threads")->capture_default_str();
  app.add_option("--time-limit", o.time_limit_s, "stop and save after SEC seconds (0: none)");
  app.add_flag("--no-augment", no_augment, "no random-shift augmentation");
  app.add_option("--proprio-dropout", o.sampling.proprio_dropout,
                 "share of samples (0-1) whose proprio is replaced by its mean, so that a "
                 "policy must read the cameras instead of extrapolating the measured joints")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--x0-weight-cap", o.sampling.x0_weight_cap,
                 "weigh each sample's diffusion loss by (1 - abar_t) / abar_t, clamped to "
                 "[1, C], so that high-noise steps, where the chunk must come from the "
                 "observation, count as errors of the chunk itself (1: unweighted; a config "
                 "with \"prediction\": \"v\" prices the chunk at every step without it)")
      ->check(CLI::Range(1.0, 1e6))
      ->capture_default_str();
  app.add_option("--first-skill-repeat", o.sampling.first_skill_repeat,
                 "put each step of every demo's first skill segment (its approach, where the "
                 "initial state seen by the cameras decides the motion) K times into each epoch")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app.add_flag("--skip-bad-demos", o.data_options.skip_bad_demos,
               "leave out demonstrations that fail their checks (warning and count) instead "
               "of stopping at the first");
  app.add_option("--views", views,
                 "comma-separated camera keys in view order, under obs/ (LIBERO layout, default "
                 "agentview_rgb,eye_in_hand_rgb) or observations/images/ (ALOHA layout, "
                 "default cam_high,cam_low,cam_left_wrist,cam_right_wrist)");
  app.add_option("--proprio-keys", proprio,
                 "comma-separated keys concatenated into proprio, under obs/ (LIBERO, default "
                 "joint_states,gripper_states) or observations/ (ALOHA, default qpos)");
  app.add_option("--control-freq", o.data_options.control_freq_override,
                 "control frequency in Hz for every file (default: the file's, else 20 for "
                 "LIBERO files and 50 for ALOHA files)");
  app.add_flag("--quiet,-q", quiet, "no progress bar");
  CLI11_PARSE(app, argc, argv);

  const auto split = [](const std::string& s) {
    std::vector<std::string> out;
    size_t b = 0;
    while (b <= s.size()) {
      const size_t e = s.find(',', b);
      const std::string part = s.substr(b, e == std::string::npos ? std::string::npos : e - b);
      if (!part.empty()) out.push_back(part);
      if (e == std::string::npos) break;
      b = e + 1;
    }
    return out;
  };
  if (!views.empty()) o.data_options.view_keys = split(views);
  if (!proprio.empty()) o.data_options.proprio_keys = split(proprio);
  if (!trainer::parse_freeze(freeze, &o.freeze)) {
    std::fprintf(stderr, "smodp train: error: --freeze must be none, experts or vision\n");
    return 2;
  }
  o.export_ema = !no_ema;
  o.sampling.augment = !no_augment;
  o.progress = !quiet;
  try {
    const auto r = trainer::train(o);
    std::fprintf(stderr, "train: %lld -> %lld steps in %.1f s, last loss %.5f\n",
                 static_cast<long long>(r.start_step), static_cast<long long>(r.end_step),
                 r.seconds, r.last.total);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "smodp train: error: %s\n", e.what());
    return 1;
  }
}

#endif

}  // namespace smodp::cli
