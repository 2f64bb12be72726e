// Resumable training state in an output directory:
//   checkpoint.safetensors  the raw weights (models::write_checkpoint layout) + metadata
//   optimizer.safetensors   AdamW moments (adam.m.<name>, adam.v.<name>), EMA weights
//                           (ema.<name>), and in __metadata__ the step, seed, batch size,
//                           freeze mode and elapsed time; the sampler's generator is
//                           counter-based, so (seed, step) is its whole state
//   model.safetensors       the exported weights (EMA by default) for `smodp convert`
// Both state files are fully written and synced before either is renamed into place, and
// both carry the step, so a run killed at any instant resumes from a consistent pair.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "smodp/models/config.h"
#include "smodp/trainer/model.h"
#include "smodp/trainer/optim.h"

namespace smodp::trainer {

struct TrainState {
  TensorMap params;
  TensorMap adam_m, adam_v;
  TensorMap ema;
  int64_t step = 0;  // updates done
  uint64_t seed = 0;
  int batch = 0;
  FreezeMode freeze = FreezeMode::kNone;
  double elapsed_s = 0;  // training wall time summed over runs
  // Carried into every checkpoint (e.g. smodp.tasks, smodp.skills for the converter).
  std::map<std::string, std::string> metadata;
};

inline constexpr const char* kCheckpointFile = "checkpoint.safetensors";
inline constexpr const char* kOptimizerFile = "optimizer.safetensors";
inline constexpr const char* kModelFile = "model.safetensors";

void save_train_state(const std::string& dir, const models::ModelConfig& cfg, const TrainState& s,
                      bool export_ema);
// Reads the pair; throws SafeTensorsError / std::runtime_error if either is missing,
// inconsistent with the other, or not of this config.
TrainState load_train_state(const std::string& dir, const models::ModelConfig& cfg);
bool has_train_state(const std::string& dir);

}  // namespace smodp::trainer
