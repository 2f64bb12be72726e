#include "smodp/sim/tasks.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sim_random.h"

namespace smodp::sim {
namespace {

// Where items may stand (their centres), the free gap between two items, and how far an
// initial state moves an item from its task's nominal place.
constexpr float kTableX[2] = {-0.19f, 0.19f};
constexpr float kTableY[2] = {-0.13f, 0.15f};
constexpr float kItemGap = 0.02f;
constexpr float kJitterXY = 0.025f;
constexpr float kJitterYaw = 0.3f;

struct Colour {
  const char* name;
  float rgba[4];
};

constexpr Colour kObjectColours[] = {
    {"red", {0.85f, 0.15f, 0.12f, 1}},   {"green", {0.2f, 0.7f, 0.25f, 1}},
    {"blue", {0.15f, 0.3f, 0.85f, 1}},   {"yellow", {0.95f, 0.85f, 0.15f, 1}},
    {"purple", {0.55f, 0.25f, 0.7f, 1}}, {"orange", {0.95f, 0.5f, 0.1f, 1}},
};

std::vector<ObjectSpec> all_objects() {
  std::vector<ObjectSpec> out;
  for (const auto& c : kObjectColours) {
    const struct {
      const char* noun;
      Shape shape;
      float half[3];
    } shapes[] = {{"cube", Shape::kCube, {0.02f, 0.02f, 0.02f}},
                  {"block", Shape::kBlock, {0.016f, 0.03f, 0.016f}},
                  {"can", Shape::kCan, {0.018f, 0.018f, 0.025f}}};
    for (const auto& s : shapes) {
      ObjectSpec o;
      o.name = std::string(c.name) + " " + s.noun;
      o.shape = s.shape;
      std::copy(c.rgba, c.rgba + 4, o.rgba);
      std::copy(s.half, s.half + 3, o.half);
      out.push_back(o);
    }
  }
  return out;
}

std::vector<ReceptacleSpec> all_receptacles() {
  auto make = [](const char* name, ReceptacleKind k, float r, float g, float b, float hx, float hy,
                 float wall) {
    ReceptacleSpec s;
    s.name = name;
    s.kind = k;
    s.rgba[0] = r, s.rgba[1] = g, s.rgba[2] = b, s.rgba[3] = 1;
    s.half[0] = hx, s.half[1] = hy;
    s.wall = wall;
    return s;
  };
  return {make("white plate", ReceptacleKind::kPlate, 0.95f, 0.95f, 0.95f, 0.06f, 0.06f, 0),
          make("blue plate", ReceptacleKind::kPlate, 0.4f, 0.6f, 0.95f, 0.06f, 0.06f, 0),
          make("pink plate", ReceptacleKind::kPlate, 0.95f, 0.6f, 0.75f, 0.06f, 0.06f, 0),
          make("green pad", ReceptacleKind::kPad, 0.3f, 0.85f, 0.4f, 0.05f, 0.05f, 0),
          make("yellow pad", ReceptacleKind::kPad, 0.95f, 0.9f, 0.4f, 0.05f, 0.05f, 0),
          make("purple pad", ReceptacleKind::kPad, 0.65f, 0.45f, 0.85f, 0.05f, 0.05f, 0),
          make("brown tray", ReceptacleKind::kTray, 0.55f, 0.38f, 0.22f, 0.06f, 0.06f, 0.02f),
          make("grey basket", ReceptacleKind::kBasket, 0.5f, 0.5f, 0.52f, 0.055f, 0.055f, 0.045f)};
}

std::string safe_name(std::string s) {
  for (auto& c : s)
    if (c == ' ') c = '_';
  return s;
}

std::string phrase(const ObjectSpec& o, const ReceptacleSpec& r) {
  return "the " + o.name + (r.relation() == Relation::kIn ? " in the " : " on the ") + r.name;
}

// The scene of a task: its goals' objects and receptacles plus distractors chosen so that
// no distractor shares a name with a target.
Task make_task(const std::vector<std::pair<int, int>>& pairs, uint64_t seed, int max_steps) {
  const auto objs = all_objects();
  const auto recs = all_receptacles();
  Task t;
  std::vector<int> oi, ri;
  for (const auto& [o, r] : pairs) {
    Goal g;
    auto fo = std::find(oi.begin(), oi.end(), o);
    if (fo == oi.end()) oi.push_back(o), fo = oi.end() - 1;
    auto fr = std::find(ri.begin(), ri.end(), r);
    if (fr == ri.end()) ri.push_back(r), fr = ri.end() - 1;
    g.object = static_cast<int>(fo - oi.begin());
    g.receptacle = static_cast<int>(fr - ri.begin());
    t.goals.push_back(g);
  }
  Rng rng(seed);
  while (oi.size() < pairs.size() + 2) {
    const int o = static_cast<int>(rng.below(objs.size()));
    if (std::find(oi.begin(), oi.end(), o) == oi.end()) oi.push_back(o);
  }
  while (ri.size() < std::min<size_t>(pairs.size() + 1, 3)) {
    const int r = static_cast<int>(rng.below(recs.size()));
    if (std::find(ri.begin(), ri.end(), r) == ri.end()) ri.push_back(r);
  }
  for (int o : oi) t.objects.push_back(objs[o]);
  for (int r : ri) t.receptacles.push_back(recs[r]);
  std::string instr, name;
  for (size_t i = 0; i < t.goals.size(); ++i) {
    const int g = static_cast<int>(i);
    instr += i ? " and then " + goal_instruction(t, g) : goal_instruction(t, g);
    name += (i ? "_then_" : "") + goal_name(t, g);
  }
  t.instruction = instr;
  t.name = name;
  t.max_steps = max_steps;
  return t;
}

}  // namespace

std::string goal_instruction(const Task& t, int goal) {
  const Goal& g = t.goals.at(static_cast<size_t>(goal));
  return "put " + phrase(t.objects[g.object], t.receptacles[g.receptacle]);
}

std::string goal_name(const Task& t, int goal) {
  const Goal& g = t.goals.at(static_cast<size_t>(goal));
  const ReceptacleSpec& r = t.receptacles[g.receptacle];
  return safe_name(t.objects[g.object].name) + (r.relation() == Relation::kIn ? "_in_" : "_on_") +
         safe_name(r.name);
}

std::string skill_approach(const ObjectSpec& o) {
  return "approach " + o.name;
}
std::string skill_pick(const ObjectSpec& o) {
  return "pick up " + o.name;
}
std::string skill_move(const ReceptacleSpec& r) {
  return "move to " + r.name;
}
std::string skill_place(const ObjectSpec& o, const ReceptacleSpec& r) {
  return "place " + phrase(o, r).substr(4);  // drop the leading "the "
}

std::vector<std::string> Task::skill_labels() const {
  std::vector<std::string> out;
  for (const auto& g : goals) {
    const auto& o = objects[g.object];
    const auto& r = receptacles[g.receptacle];
    out.push_back(skill_approach(o));
    out.push_back(skill_pick(o));
    out.push_back(skill_move(r));
    out.push_back(skill_place(o, r));
  }
  return out;
}

std::vector<std::string> suite_names() {
  return {"multi", "long", "ood"};
}

Suite make_suite(const std::string& name) {
  // One seeded order of every (object, receptacle) pair; `multi` takes the first pairs, `ood`
  // later pairs whose object and receptacle both occur in `multi` but never together.
  const int n_obj = static_cast<int>(all_objects().size());
  const int n_rec = static_cast<int>(all_receptacles().size());
  std::vector<std::pair<int, int>> pairs;
  for (int o = 0; o < n_obj; ++o)
    for (int r = 0; r < n_rec; ++r) pairs.emplace_back(o, r);
  Rng rng(0x5eed5eedULL);
  for (size_t i = pairs.size() - 1; i > 0; --i) std::swap(pairs[i], pairs[rng.below(i + 1)]);
  constexpr int kMulti = 20, kOod = 10, kLong = 10;
  std::vector<std::pair<int, int>> multi(pairs.begin(), pairs.begin() + kMulti);
  Suite s;
  s.name = name;
  if (name == "multi") {
    for (int i = 0; i < kMulti; ++i) s.tasks.push_back(make_task({multi[i]}, 1000 + i, 300));
  } else if (name == "ood") {
    for (size_t i = kMulti; i < pairs.size() && static_cast<int>(s.tasks.size()) < kOod; ++i) {
      // Plain copies, not a structured binding: C++17 does not let a lambda capture those.
      const auto o = pairs[i].first, r = pairs[i].second;
      const bool seen_o =
          std::any_of(multi.begin(), multi.end(), [&](auto p) { return p.first == o; });
      const bool seen_r =
          std::any_of(multi.begin(), multi.end(), [&](auto p) { return p.second == r; });
      if (seen_o && seen_r) s.tasks.push_back(make_task({pairs[i]}, 2000 + i, 300));
    }
  } else if (name == "long") {
    for (int i = 0; i < kLong; ++i) {
      // Two goals on one object cannot both hold: the second goal's object must differ.
      auto a = multi[(2 * i) % kMulti], b = multi[(2 * i + 1) % kMulti];
      for (int k = 2 * i + 3; a.first == b.first; ++k) b = multi[k % kMulti];
      s.tasks.push_back(make_task({a, b}, 3000 + i, 560));
    }
  } else {
    throw std::invalid_argument("unknown suite '" + name + "' (multi, long, ood)");
  }
  return s;
}

InitialState initial_state(const Suite& suite, int task, int index) {
  const Task& t = suite.tasks.at(static_cast<size_t>(task));
  struct Disc {
    float x, y, r;
  };
  // Receptacles first: they are the largest.
  std::vector<float> radii;
  for (const auto& r : t.receptacles)
    radii.push_back(std::hypot(r.half[0], r.half[1]) + (r.wall > 0 ? 0.01f : 0.0f));
  for (const auto& o : t.objects) radii.push_back(std::hypot(o.half[0], o.half[1]));
  auto apart = [](const std::vector<Disc>& placed, float x, float y, float r, float gap) {
    for (const auto& d : placed)
      if (std::hypot(x - d.x, y - d.y) <= d.r + r + gap) return false;
    return true;
  };
  // The task's layout: one nominal (x, y, yaw) per item, seeded by the task alone. Items sit
  // up to kJitterXY further apart than a state needs, so the all-nominal state is valid.
  Rng layout_rng(hash_seed(suite.name, static_cast<uint64_t>(task), ~0ULL));
  std::vector<Disc> nominal;
  std::vector<float> nominal_yaw;
  // Placing items one by one can corner itself (a plate in the middle leaves no room for the
  // second): then the whole layout is drawn again. A crowded scene (the `long` suite's seven
  // items) may need a smaller extra gap; the jittered draws below then redraw more often.
  for (int layout = 0; layout < 1500 && nominal.size() < radii.size(); ++layout) {
    const float slack = kJitterXY * static_cast<float>(2 - layout / 500) / 2;
    nominal.clear(), nominal_yaw.clear();
    for (float r : radii) {
      bool ok = false;
      for (int attempt = 0; attempt < 200 && !ok; ++attempt) {
        const float x = layout_rng.uniform(kTableX[0] + kJitterXY, kTableX[1] - kJitterXY);
        const float y = layout_rng.uniform(kTableY[0] + kJitterXY, kTableY[1] - kJitterXY);
        if ((ok = apart(nominal, x, y, r, kItemGap + slack))) {
          nominal.push_back({x, y, r});
          nominal_yaw.push_back(layout_rng.uniform(-0.4f, 0.4f));
        }
      }
      if (!ok) break;
    }
  }
  if (nominal.size() < radii.size())
    throw std::runtime_error("initial_state: cannot lay out every item of task " + t.name);
  // The state: every item moved within +-kJitterXY and +-kJitterYaw of its nominal place, as
  // LIBERO's per-object initial regions do; a draw that overlaps is redrawn.
  Rng rng(hash_seed(suite.name, static_cast<uint64_t>(task), static_cast<uint64_t>(index)));
  std::vector<Disc> placed;
  std::vector<float> yaw;
  for (int draw = 0; draw < 100 && placed.size() < nominal.size(); ++draw) {
    placed.clear(), yaw.clear();
    for (size_t i = 0; i < nominal.size(); ++i) {
      const float x = nominal[i].x + rng.uniform(-kJitterXY, kJitterXY);
      const float y = nominal[i].y + rng.uniform(-kJitterXY, kJitterXY);
      const float a = nominal_yaw[i] + rng.uniform(-kJitterYaw, kJitterYaw);
      if (!apart(placed, x, y, nominal[i].r, kItemGap)) break;
      placed.push_back({x, y, nominal[i].r});
      yaw.push_back(a);
    }
  }
  if (placed.size() < nominal.size()) placed = nominal, yaw = nominal_yaw;
  InitialState s;
  const size_t n_rec = t.receptacles.size();
  for (size_t i = 0; i < placed.size(); ++i) {
    auto& out = i < n_rec ? s.receptacle_xy_yaw : s.object_xy_yaw;
    out.insert(out.end(), {placed[i].x, placed[i].y, yaw[i]});
  }
  return s;
}

}  // namespace smodp::sim
