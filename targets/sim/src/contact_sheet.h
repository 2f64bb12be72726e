// The evaluation's contact sheet: for a few episodes, a strip of camera frames (agentview over
// eye-in-hand) with the skill the policy predicted written under each.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sim {

class SheetStrip {
 public:
  SheetStrip(const std::string& dir, int index, const std::string& title);
  // Keeps one frame in every kEvery steps, up to kFrames.
  void add(const std::vector<uint8_t>& agentview, const std::vector<uint8_t>& eye_in_hand, int size,
           int step, const std::string& skill);
  // Writes the strip as <dir>/strip_<index>.png.
  void finish(bool success);

  static constexpr int kEvery = 8;
  static constexpr int kFrames = 10;

 private:
  std::string dir_, title_;
  int index_;
  struct Frame {
    std::vector<uint8_t> top, bottom;
    int size, step;
    std::string skill;
  };
  std::vector<Frame> frames_;
};

// Stacks the strips of `dir` into one PNG at `path`, then removes `dir`.
void assemble_contact_sheet(const std::string& dir, const std::string& path, int strips);

}  // namespace smodp::sim
