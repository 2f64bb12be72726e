// The training set (demos + per-step skill labels + embeddings), its normalisation
// statistics, and the seeded minibatch sampler (docs/data.md).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "smodp/models/config.h"
#include "smodp/trainer/annotations.h"
#include "smodp/trainer/batch.h"
#include "smodp/trainer/data.h"
#include "smodp/trainer/embeddings.h"
#include "smodp/trainer/model.h"

namespace smodp::trainer {

struct TrainingSet {
  std::vector<Demo> demos;
  std::vector<std::vector<SkillSegment>> segments;  // per demo
  std::vector<std::vector<int>> step_label;         // per demo, per step: index into labels
  std::vector<std::string> labels;                  // distinct skill labels, sorted
  std::vector<std::vector<float>> label_unit;       // norm(embedding) per label
  std::vector<std::string> tasks;                   // distinct instructions, sorted
  std::vector<std::vector<float>> task_embedding;   // goal embedding per task (as given)
  std::vector<int> demo_task;                       // per demo: index into tasks
  int64_t total_steps() const;
};

// Joins demos with their annotations and embeddings. Every demo must be annotated (error
// naming the demo and the keys tried otherwise), unless `skipped` is given: then a demo
// whose annotation is missing or does not fit it is left out and the error appended there.
TrainingSet build_training_set(std::vector<Demo> demos, const AnnotationSet& annotations,
                               const EmbeddingTable& embeddings,
                               double end_tolerance_s = kDefaultEndToleranceS,
                               std::vector<std::string>* skipped = nullptr);

struct NormStats {
  float image_mean[3] = {0.5f, 0.5f, 0.5f};
  float image_std[3] = {0.25f, 0.25f, 0.25f};
  std::vector<float> proprio_mean, proprio_std, action_min, action_max;
};

// Image mean/std per channel over up to `max_frames` frames per view spread evenly over the
// whole set (every pixel of those frames); proprio mean/std (population) and action min/max
// over every step.
NormStats compute_stats(const TrainingSet& set, int max_frames = 256);
void write_stats(const NormStats& s, TensorMap* params);
NormStats read_stats(const TensorMap& params);

// Random-shift augmentation: pad by this many pixels (replicating the border), crop back.
inline constexpr int kShiftPad = 4;

// Minibatches as a pure function of (seed, step, batch size), so a resumed run draws exactly
// the batches an uninterrupted one would. Samples (demo, t) without replacement within an
// epoch (a seeded permutation of every step of every demo per epoch); all per-sample
// randomness (shift, diffusion step, noise) comes from a counter-based stream keyed by
// (seed, step, sample).
//
// proprio_dropout is the share of samples whose proprio is replaced by the statistics' mean
// (0 after normalisation): a policy whose actions are absolute joint targets can otherwise
// predict most of a demonstration from the measured joints alone and never learn to read
// the cameras, which are the only thing telling apart initial states that share one pose.
//
// x0_weight_cap > 1 gives each sample the L_diff weight clamp((1 - abar_t) / abar_t, 1, cap)
// (docs/model.md §10): the eps loss weighs an error of the predicted chunk at diffusion step t
// by abar_t / (1 - abar_t), so at high noise, where the chunk must come from the observation
// alone, what only the cameras can tell costs almost nothing. Up to the cap this weight makes
// those steps count as an error of the chunk itself would. 1 (the default) leaves the batch's
// weights empty: every sample weighs 1.
//
// first_skill_repeat K > 1 puts each step of every demo's first skill segment (its opening
// label, up to the first change) K times into each epoch instead of once. That segment (an
// approach) is where the initial state, which only the cameras show, decides the motion; later
// steps can mostly be predicted from the measured joints, so without it the samples that need
// the cameras are a small share of every batch.
struct SamplerOptions {
  bool augment = true;
  double proprio_dropout = 0;
  double x0_weight_cap = 1;
  int first_skill_repeat = 1;
};

class Sampler {
 public:
  Sampler(const TrainingSet& set, const models::ModelConfig& cfg, const NormStats& stats,
          uint64_t seed, const SamplerOptions& options = {});
  void sample(int64_t step, int batch_size, Batch* out);

  // The (demo, t) the sampler uses for global position p = step * B + b.
  std::pair<int, int> item(int64_t position);

 private:
  const std::vector<uint32_t>& permutation(int64_t epoch);

  const TrainingSet& set_;
  models::ModelConfig cfg_;
  NormStats stats_;
  uint64_t seed_;
  bool augment_;
  double proprio_dropout_;
  std::vector<float> step_weight_;  // per diffusion step; empty: no weights
  std::vector<std::pair<int, int>> items_;
  int64_t perm_epoch_ = -1;
  std::vector<uint32_t> perm_;
};

// Fills one sample's images (all views and frames) for demo d at step t with the given crop
// offsets per view (0..2*kShiftPad; kShiftPad = no shift). Exposed for tests.
void fill_images(const Demo& d, int t, int n_frames, const int* off_x, const int* off_y,
                 float* out);

}  // namespace smodp::trainer
