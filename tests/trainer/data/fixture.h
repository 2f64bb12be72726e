// Writes small LIBERO-layout HDF5 files with the HDF5 C API, optionally broken in one way, so
// the tests exercise the reader on exactly the layout LIBERO and the simulator produce.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::test {

struct FixtureOptions {
  int demos = 3;
  int steps = 20;
  int image_size = 64;
  std::string instruction = "put the red cup on the plate";
  bool problem_info = true;       // data.attrs["problem_info"] JSON (else language_instruction)
  bool has_instruction = true;    // false: no instruction at all
  double control_freq = 20.0;     // written into data.attrs["env_args"]; <= 0: not written
  std::vector<int> demo_numbers;  // default 0..demos-1
  // Breakages.
  std::string drop_key;      // e.g. "obs/eye_in_hand_rgb", "actions"
  int nan_action_step = -1;  // NaN in actions[step][3] of the first demo
  int short_key_steps = -1;  // obs/joint_states of the first demo has this many rows
};

// Pixel value of the fixture's images, so tests can check what the reader returns.
inline uint8_t fixture_pixel(int demo, int view, int t, int y, int x, int c) {
  return static_cast<uint8_t>((demo * 37 + view * 71 + t * 13 + y * 3 + x * 5 + c * 50) & 0xFF);
}
inline float fixture_action(int demo, int t, int j) {
  return 0.01f * static_cast<float>(t) * (j + 1) - 0.1f * demo + (j == 6 ? 0.5f : 0.0f);
}
inline float fixture_joint(int demo, int t, int j) {
  return 0.1f * j + 0.02f * t + demo;
}
inline float fixture_gripper(int demo, int t, int j) {
  return j == 0 ? 0.04f : -0.04f * t;
}

void write_fixture(const std::string& path, const FixtureOptions& o = {});

// One episode in ALOHA's layout: /observations/{qpos, qvel, images/<camera>} and /action
// ([T, 14], float32 as ALOHA's recorder writes), four cameras (cam_high, cam_low,
// cam_left_wrist, cam_right_wrist), a language_instruction attribute on the root unless
// `has_instruction` is false, no control frequency (ALOHA's files state none: 50 Hz).
// Values: fixture_pixel(episode, camera, ...), qpos[t][j] = fixture_joint(episode, t, j),
// action[t][j] = fixture_action(episode, t, j); drop_key names a dataset to leave out.
void write_aloha_fixture(const std::string& path, int episode, const FixtureOptions& o = {});

// The annotation JSON the fixture's demos expect: two skills per demo, split at the middle.
std::string fixture_annotations(const std::string& file_stem, const FixtureOptions& o = {});

std::string temp_dir(const std::string& name);  // fresh, empty directory under the build tree

}  // namespace smodp::test
