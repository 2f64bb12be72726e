// Demonstrations in HDF5 (docs/data.md), in either of two layouts, told apart per file:
// - LIBERO's: one file holds the group data/ with demos
//   data/demo_<i>/{obs/<camera>, obs/<proprio keys>, actions, dones};
// - ALOHA's: one file is one episode, /observations/{qpos, qvel, images/<camera>} and /action
//   at the root, one folder of episode files per task. The demo is named after the file
//   ("episode_<i>") and its task after the folder, so its annotation key is
//   "<folder>/episode_<i>".
//
// Everything is read into memory once (uint8 images, float proprio and actions), so sampling
// a batch never touches the disk.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "smodp/models/config.h"

namespace smodp::trainer {

// Any problem with the demonstrations; the message names the file and, where it applies,
// the demo and the key.
struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline constexpr double kDefaultControlFreq = 20.0;

inline constexpr double kAlohaControlFreq = 50.0;

enum class DataLayout { kLibero, kAloha };
const char* to_string(DataLayout layout);

struct DataOptions {
  // Camera keys, in view order (view 0 first): under obs/ (LIBERO) or observations/images/
  // (ALOHA). Empty: the layout's own cameras, LIBERO's agentview_rgb and eye_in_hand_rgb or
  // ALOHA's cam_high, cam_low, cam_left_wrist and cam_right_wrist.
  std::vector<std::string> view_keys;
  // Keys concatenated (in order) into the proprio vector, each (T, n) or (T,), under obs/ or
  // observations/. Empty: LIBERO's joint_states and gripper_states, or ALOHA's qpos.
  std::vector<std::string> proprio_keys;
  // Used when a file does not state its control frequency; 0: the layout's (LIBERO 20 Hz,
  // ALOHA 50 Hz).
  double default_control_freq = 0.0;
  // > 0: use this frequency for every file, whatever the file says.
  double control_freq_override = 0.0;
  // Large real datasets have a few broken episodes: leave out a demo (or a whole file) that
  // fails its checks, with its error in `skipped`, instead of stopping at the first one.
  bool skip_bad_demos = false;
};

// The cameras and proprio keys a layout uses when DataOptions leaves them empty.
std::vector<std::string> default_view_keys(DataLayout layout);
std::vector<std::string> default_proprio_keys(DataLayout layout);

struct Demo {
  std::string file;  // path of the HDF5 file
  DataLayout layout = DataLayout::kLibero;
  std::string file_stem;    // file name without directory and extension (ALOHA: the folder's)
  std::string name;         // "demo_<i>" (ALOHA: the file stem, "episode_<i>")
  int index = 0;            // i
  std::string instruction;  // problem_info["language_instruction"]
  double control_freq = kDefaultControlFreq;
  int length = 0;                           // T
  int image_size = 0;                       // S
  int proprio_dim = 0;                      // P
  int action_dim = 0;                       // A
  std::vector<std::vector<uint8_t>> views;  // per view: [T][S][S][3] RGB
  std::vector<float> proprio;               // [T][P]
  std::vector<float> actions;               // [T][A]

  // The key of this demo in an annotation file: "<file stem>/demo_<i>" (ALOHA:
  // "<folder>/episode_<i>").
  std::string key() const { return file_stem + "/" + name; }
  // "<file>:demo_<i>" for error messages.
  std::string where() const { return file + ":" + name; }
  const uint8_t* image(int view, int t) const {
    return views[view].data() + static_cast<size_t>(t) * image_size * image_size * 3;
  }
  int n_views() const { return static_cast<int>(views.size()); }
};

// --data arguments: a directory contributes every *.hdf5 / *.h5 inside it and inside its
// immediate subdirectories (ALOHA's folders per task), a file itself. The result is sorted, so the sample order does not depend on the order the
// file system lists a directory in. Throws DataError if a path does not exist or nothing is
// found.
std::vector<std::string> expand_data_paths(const std::vector<std::string>& args);

// Reads every demo of one file, in numeric order of <i>. If `cfg` is given, the data must
// fit it (views, image size, proprio and action dims).
// With opts.skip_bad_demos a demo that fails is left out and its DataError message appended
// to `skipped` (which must then be given); a file without a single readable demo still throws.
std::vector<Demo> read_demo_file(const std::string& path, const DataOptions& opts,
                                 const models::ModelConfig* cfg = nullptr,
                                 std::vector<std::string>* skipped = nullptr);

// All demos of all files, files in the order given.
// With opts.skip_bad_demos a file that cannot be read at all is skipped as well.
std::vector<Demo> read_demos(const std::vector<std::string>& files, const DataOptions& opts,
                             const models::ModelConfig* cfg = nullptr,
                             std::vector<std::string>* skipped = nullptr);

}  // namespace smodp::trainer
