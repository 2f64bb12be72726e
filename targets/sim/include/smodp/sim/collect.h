// `smodp sim collect`: scripted demonstrations in LIBERO's HDF5 layout, with the expert's
// skill segments as annotations in the paper's JSON and the task list the trainer and
// converter take.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sim {

struct CollectOptions {
  std::string suite = "multi";
  int demos_per_task = 10;
  int image_size = 64;
  std::string out_dir;
  int workers = 0;    // 0: one per core
  uint64_t seed = 0;  // varies the expert's motion noise
  float expert_noise = 0.05f;
  std::vector<int> tasks;  // empty: every task of the suite
  // The paper's label-noise study: the share of skill segments given another skill's label,
  // and the share of boundaries between skills shifted by up to +-10 steps.
  double corrupt_labels = 0.0;
  double shift_boundaries = 0.0;
  bool progress = true;
};

struct CollectResult {
  int demos = 0;
  int expert_failures = 0;  // episodes the expert did not finish, replaced by others
  int64_t steps = 0;
  double seconds = 0.0;
  std::vector<std::string> files;
};

// Writes into out_dir: <task>_demo.hdf5 per task, annotations.json (keys "<file stem>/demo_<i>",
// boundaries in seconds at the control frequency), tasks.json ([{name, instruction}]),
// skills.json (every skill label). Throws std::runtime_error on failure.
CollectResult collect(const CollectOptions& opts);

}  // namespace smodp::sim
