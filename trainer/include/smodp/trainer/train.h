// The training loop behind `smodp train` (docs/data.md, "Training"): data -> statistics ->
// seeded batches -> TrainModel::forward_backward -> clipping -> AdamW -> EMA, with losses.csv,
// loss_curve.png and resumable checkpoints in the output directory.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "smodp/trainer/annotations.h"
#include "smodp/trainer/data.h"
#include "smodp/trainer/model.h"
#include "smodp/trainer/optim.h"
#include "smodp/trainer/sampler.h"

namespace smodp::trainer {

struct TrainOptions {
  std::string config;             // built-in name or JSON file
  std::vector<std::string> data;  // directories and/or HDF5 files
  std::string annotations;        // skill annotation JSON
  std::string embeddings;         // optional embedding table (else the lexical encoder)
  std::string out_dir;
  int64_t steps = 1000;
  int batch = 32;
  double lr = 1e-4, min_lr = 0.0;
  int64_t warmup = -1;  // < 0: min(500, steps / 10)
  AdamWOptions adamw;
  double clip = 1.0;  // global gradient norm; <= 0 disables
  double ema_decay = 0.999;
  bool export_ema = true;  // model.safetensors holds the EMA (else the raw) weights
  uint64_t seed = 0;
  FreezeMode freeze = FreezeMode::kNone;
  std::string init_from;  // start from this checkpoint's weights
  // Where the normalisation statistics come from: "data", "checkpoint" (the --init-from
  // one), or "auto" = checkpoint with --init-from (its frozen parts were trained on them),
  // data otherwise.
  std::string stats = "auto";
  int stat_frames = 256;
  bool resume = false;        // continue from out_dir's checkpoint and optimiser state
  int64_t save_every = 1000;  // <= 0: only at the end
  int threads = 2;
  double time_limit_s = 0;  // > 0: stop (and save) after this many seconds
  SamplerOptions sampling;  // augmentation, proprio dropout, loss weights, repeats (sampler.h)
  bool progress = true;     // progress bar on stderr
  DataOptions data_options;
  double end_tolerance_s = kDefaultEndToleranceS;
};

struct TrainSummary {
  int64_t start_step = 0;  // updates already done when this run started (resume)
  int64_t end_step = 0;    // updates done when it stopped
  bool completed = false;  // reached opts.steps (not stopped by the time limit or a signal)
  LossTerms last;
  double seconds = 0;  // wall time of this run
  int64_t trainable_parameters = 0, total_parameters = 0;
  // With data_options.skip_bad_demos: the error of every demo or file left out.
  std::vector<std::string> skipped;
};

// Runs training; throws (DataError, AnnotationError, EmbeddingError, SafeTensorsError,
// ConfigError, std::runtime_error) with a message naming what is wrong.
TrainSummary train(const TrainOptions& opts);

}  // namespace smodp::trainer
