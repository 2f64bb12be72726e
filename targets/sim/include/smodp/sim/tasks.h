// The simulated suites: LIBERO-like pick-and-place tasks built from verb-noun skills.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace smodp::sim {

enum class Shape : uint8_t { kCube, kBlock, kCan };
enum class ReceptacleKind : uint8_t { kPlate, kPad, kTray, kBasket };
enum class Relation : uint8_t { kOn, kIn };

struct ObjectSpec {
  std::string name;  // "red cube"
  Shape shape;
  float rgba[4];
  float half[3];  // half extents (x, y, z); a can uses half[0] as radius
};

struct ReceptacleSpec {
  std::string name;  // "blue plate"
  ReceptacleKind kind;
  float rgba[4];
  float half[2];  // inner half extents in x, y (plate: radius in half[0])
  float wall;     // wall height above the base (0 for plates and pads)
  Relation relation() const {
    return kind == ReceptacleKind::kTray || kind == ReceptacleKind::kBasket ? Relation::kIn
                                                                            : Relation::kOn;
  }
};

// One pick-and-place step of a task: put `object` on/in `receptacle` (indices into the
// task's scene lists).
struct Goal {
  int object;
  int receptacle;
};

struct Task {
  std::string name;                         // file-name safe, e.g. "put_red_cube_on_blue_plate"
  std::string instruction;                  // "put the red cube on the blue plate"
  std::vector<ObjectSpec> objects;          // targets first, then distractors
  std::vector<ReceptacleSpec> receptacles;  // targets first, then distractors
  std::vector<Goal> goals;                  // one (multi, ood) or two (long)
  int max_steps = 300;                      // the episode step cap

  // The task's skills in order: approach X, pick up X, move to Y, place X on/in Y per goal.
  std::vector<std::string> skill_labels() const;
};

struct Suite {
  std::string name;  // multi | long | ood
  std::vector<Task> tasks;
};

std::vector<std::string> suite_names();
// Throws std::invalid_argument for an unknown suite.
Suite make_suite(const std::string& name);

inline constexpr int kInitialStatesPerTask = 50;

// A fixed, seeded initial placement of a task's objects and receptacles: (x, y, yaw) per item,
// objects then receptacles, on the table without overlaps.
struct InitialState {
  std::vector<float> object_xy_yaw;      // 3 per object
  std::vector<float> receptacle_xy_yaw;  // 3 per receptacle
};
// `index` in [0, kInitialStatesPerTask) for the fixed evaluation states; any other index
// gives further states (used for collecting training demonstrations).
InitialState initial_state(const Suite& suite, int task, int index);

// One goal of a task as a task of its own: "put the red cube on the blue plate" and
// "red_cube_on_blue_plate", the instruction and name of the one-goal task with that pair (the
// `multi` and `ood` tasks are such tasks; a `long` task's goals are `multi` tasks).
std::string goal_instruction(const Task& t, int goal);
std::string goal_name(const Task& t, int goal);

std::string skill_approach(const ObjectSpec& o);
std::string skill_pick(const ObjectSpec& o);
std::string skill_move(const ReceptacleSpec& r);
std::string skill_place(const ObjectSpec& o, const ReceptacleSpec& r);

}  // namespace smodp::sim
