#include "smodp/sim/bimanual_tasks.h"

#include <algorithm>
#include <stdexcept>

#include "sim_random.h"

namespace smodp::sim {
namespace {

BimanualItem item(const char* name, BimanualItemKind kind, float r, float g, float b) {
  BimanualItem it;
  it.name = name;
  it.kind = kind;
  it.rgba[0] = r, it.rgba[1] = g, it.rgba[2] = b, it.rgba[3] = 1;
  return it;
}

std::vector<BimanualItem> three_cubes() {
  return {item("red cube", BimanualItemKind::kCube, 0.85f, 0.15f, 0.12f),
          item("green cube", BimanualItemKind::kCube, 0.2f, 0.7f, 0.25f),
          item("blue cube", BimanualItemKind::kCube, 0.15f, 0.3f, 0.85f)};
}

BimanualItem pad() {
  return item("target pad", BimanualItemKind::kPad, 0.92f, 0.92f, 0.88f);
}

const char* arm_name(int arm) {
  return arm == kLeftArm ? "left" : "right";
}

BimanualTask hand_over(const std::string& colour, int giver, bool distractors) {
  BimanualTask t;
  t.kind = BimanualTaskKind::kHandOver;
  t.giver = giver;
  if (distractors) {
    t.items = three_cubes();
  } else {
    for (const auto& c : three_cubes())
      if (c.name == colour + " cube") t.items.push_back(c);
  }
  t.items.push_back(pad());
  t.pad = static_cast<int>(t.items.size()) - 1;
  for (size_t i = 0; i < t.items.size(); ++i)
    if (t.items[i].name == colour + " cube") t.object = static_cast<int>(i);
  const std::string receiver = arm_name(1 - giver);
  if (distractors) {
    t.name = "hand_over_" + colour + "_cube";
    t.instruction =
        "hand the " + colour + " cube over to the " + receiver + " arm and place it on the pad";
  } else {
    t.name = "transfer_" + colour + "_cube";
    t.instruction =
        "transfer the " + colour + " cube to the " + receiver + " arm and place it on the pad";
  }
  return t;
}

BimanualTask insertion() {
  BimanualTask t;
  t.kind = BimanualTaskKind::kInsert;
  t.name = "insert_peg_into_socket";
  t.instruction = "insert the peg into the socket";
  t.items = {item("socket", BimanualItemKind::kSocket, 0.45f, 0.5f, 0.6f),
             item("peg", BimanualItemKind::kPeg, 0.95f, 0.55f, 0.1f)};
  t.socket = 0;
  t.peg = 1;
  t.max_steps = 600;
  return t;
}

// Nominal place of an item and how far a state moves it (uniformly, per axis).
struct Region {
  float x, y, dx, dy, dyaw;
};

}  // namespace

std::vector<std::string> BimanualTask::skill_labels() const {
  if (kind == BimanualTaskKind::kInsert)
    return {"approach peg and socket", "pick up peg and socket", "align peg with socket",
            "insert peg into socket"};
  const std::string& o = items[object].name;
  return {"approach " + o, "pick up " + o, "hand over " + o, "place " + o};
}

std::vector<std::string> bimanual_suite_names() {
  return {"bimanual"};
}

std::string default_suite(const std::string& robot) {
  return robot == "bimanual" ? "bimanual" : "multi";
}

BimanualSuite make_bimanual_suite(const std::string& name) {
  if (name != "bimanual")
    throw std::invalid_argument("unknown bimanual suite '" + name + "' (bimanual)");
  BimanualSuite s;
  s.name = name;
  s.tasks.push_back(hand_over("red", kRightArm, false));
  s.tasks.push_back(insertion());
  for (const char* c : {"red", "green", "blue"}) s.tasks.push_back(hand_over(c, kLeftArm, true));
  return s;
}

BimanualState bimanual_initial_state(const BimanualSuite& suite, int task, int index) {
  const BimanualTask& t = suite.tasks.at(static_cast<size_t>(task));
  Rng rng(hash_seed(suite.name + "/" + t.name, static_cast<uint64_t>(task),
                    static_cast<uint64_t>(index)));
  // The giver's side of the table is where it picks from; the pad is on the other side, within
  // the receiver's reach with its gripper held level.
  const float side = t.giver == kLeftArm ? -1.0f : 1.0f;
  std::vector<Region> regions;
  if (t.kind == BimanualTaskKind::kInsert) {
    regions = {{-0.20f, 0.0f, 0.03f, 0.05f, 0.3f}, {0.20f, 0.0f, 0.03f, 0.05f, 0.3f}};
  } else {
    // Cubes stand in a row along y on the giver's side; which colour stands where is drawn per
    // state, so only the instruction tells the policy which one to hand over.
    std::vector<float> slots = {-0.12f, 0.0f, 0.12f};
    for (size_t i = slots.size() - 1; i > 0; --i) std::swap(slots[i], slots[rng.below(i + 1)]);
    const size_t cubes = t.items.size() - 1;
    for (size_t i = 0; i < cubes; ++i) {
      const float y = cubes == 1 ? 0.0f : slots[i];
      const float dy = cubes == 1 ? 0.06f : 0.015f;
      regions.push_back({side * 0.22f, y, cubes == 1 ? 0.03f : 0.015f, dy, 0.3f});
    }
    regions.push_back({-side * 0.12f, 0.0f, 0.03f, 0.06f, 0.0f});
  }
  BimanualState s;
  for (const auto& r : regions) {
    const float x = r.x + rng.uniform(-r.dx, r.dx);
    const float y = r.y + rng.uniform(-r.dy, r.dy);
    const float yaw = rng.uniform(-r.dyaw, r.dyaw);
    s.xy_yaw.insert(s.xy_yaw.end(), {x, y, yaw});
  }
  return s;
}

}  // namespace smodp::sim
