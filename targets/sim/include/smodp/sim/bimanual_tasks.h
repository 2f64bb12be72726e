// The bimanual suite: two 6-DoF arms facing each other across a table (ALOHA-like), with
// tasks that need both arms: handing a cube from one gripper to the other and inserting a peg
// into a socket held in the air.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "smodp/sim/tasks.h"  // kInitialStatesPerTask

namespace smodp::sim {

enum class BimanualItemKind : uint8_t { kCube, kPeg, kSocket, kPad };

// One item of a bimanual scene. Cubes, the peg and the socket are free bodies; the pad (where
// a handed-over cube goes) is fixed to the table.
struct BimanualItem {
  std::string name;  // "red cube", "peg", "socket", "target pad"
  BimanualItemKind kind;
  float rgba[4];
};

enum class BimanualTaskKind : uint8_t {
  kHandOver,  // `giver` picks `object` up, hands it to the other arm, which puts it on the pad
  kInsert,    // the left arm holds the socket, the right the peg, and inserts it
};

inline constexpr int kLeftArm = 0;
inline constexpr int kRightArm = 1;

struct BimanualTask {
  std::string name;         // "hand_over_red_cube"
  std::string instruction;  // "hand the red cube over to the right arm"
  BimanualTaskKind kind;
  std::vector<BimanualItem> items;
  int object = 0;  // kHandOver: the cube handed over (index into items)
  int pad = -1;    // kHandOver: the pad it goes on
  int peg = -1, socket = -1;
  int giver = kLeftArm;  // kHandOver: the arm that picks the cube up
  int max_steps = 700;   // the episode step cap (50 Hz)

  // The task's skills in the order the scripted expert executes them.
  std::vector<std::string> skill_labels() const;
};

struct BimanualSuite {
  std::string name;  // "bimanual"
  std::vector<BimanualTask> tasks;
};

std::vector<std::string> bimanual_suite_names();
// The suite of a robot ("single": multi, "bimanual": bimanual) when none is named.
std::string default_suite(const std::string& robot);
// Throws std::invalid_argument for an unknown suite.
BimanualSuite make_bimanual_suite(const std::string& name = "bimanual");

// A seeded placement of a task's items: (x, y, yaw) per item, in the order of task.items.
// Indices [0, kInitialStatesPerTask) are the evaluation states, the rest training states
// (the same distribution, other seeds), as in the single-arm suites.
struct BimanualState {
  std::vector<float> xy_yaw;
};
BimanualState bimanual_initial_state(const BimanualSuite& suite, int task, int index);

}  // namespace smodp::sim
