// `smodp sim collect`: scripted demonstrations in LIBERO's HDF5 layout, with the expert's
// skill segments as annotations in the paper's JSON and the task list the trainer and
// converter take.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sim {

struct CollectOptions {
  // "single": the gripper of the LIBERO-like suites; "bimanual": the two-arm robot
  // (bimanual_env.h), written in ALOHA's layout.
  std::string robot = "single";
  std::string suite;  // empty: the robot's suite (multi, bimanual)
  int demos_per_task = 10;
  int image_size = 64;
  std::string out_dir;
  int workers = 0;    // 0: one per core
  uint64_t seed = 0;  // varies the expert's motion noise
  // The expert's motion noise; < 0: the robot's default (0.05 of the single arm's action
  // range, 0.004 rad on the bimanual robot's joint targets).
  float expert_noise = -1.0f;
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
// The bimanual robot (robot "bimanual"): DIR/<task>/episode_<i>.hdf5 in ALOHA's layout
// (/observations/qpos, qvel, images/<camera>, /action, the root's language_instruction),
// annotations.json keyed "<task>/episode_<i>", tasks.json and skills.json.
CollectResult collect(const CollectOptions& opts);
CollectResult collect_bimanual(const CollectOptions& opts);

}  // namespace smodp::sim
