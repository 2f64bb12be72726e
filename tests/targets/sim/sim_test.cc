#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "smodp/sim/env.h"
#include "smodp/sim/expert.h"
#include "smodp/sim/skill_from_state.h"
#include "smodp/sim/tasks.h"

namespace smodp::sim {
namespace {

// Runs the scripted expert on a task to the end; returns whether it succeeded.
bool run_expert(const Suite& s, int task, int state, int* steps = nullptr) {
  SimEnv env(s.tasks[task], 0);
  env.reset(initial_state(s, task, state));
  ScriptedExpert ex(s.tasks[task], 17 + state);
  float a[7], run[7];
  while (!env.done()) {
    ex.act(env, a, run);  // run as the collector does: the command plus the motion noise
    env.step(run);
  }
  if (steps) *steps = env.steps();
  return env.success();
}

// The skills SkillFromState names along one expert episode, the steps on which it names the
// expert's own skill, and the run-length sequence of its labels without runs shorter than 3.
struct LabelRun {
  bool success = false;
  int steps = 0, agree = 0;
  std::vector<int> sequence;
};
LabelRun label_expert_episode(const Suite& s, int task, int state) {
  SimEnv env(s.tasks[task], 0);
  env.reset(initial_state(s, task, state));
  ScriptedExpert ex(s.tasks[task], 17 + state);
  SkillFromState labeller(s.tasks[task], env);
  LabelRun r;
  std::vector<int> labels;
  float a[7], run[7];
  while (!env.done()) {
    const int named = labeller.skill(env);
    ex.act(env, a, run);
    r.agree += named == ex.skill();
    ++r.steps;
    labels.push_back(named);
    env.step(run);
  }
  r.success = env.success();
  for (size_t i = 0; i < labels.size();) {
    size_t j = i;
    while (j < labels.size() && labels[j] == labels[i]) ++j;
    if (j - i >= 3 && (r.sequence.empty() || r.sequence.back() != labels[i]))
      r.sequence.push_back(labels[i]);
    i = j;
  }
  return r;
}

// Closed-loop profiling labels chunks with the skill the state calls for. Along the expert's
// own path that must be the expert's skill nearly always, in the task's order.
TEST(SkillFromState, FollowsTheExpertsSkillsInOrder) {
  for (const char* name : {"multi", "long"}) {
    const auto s = make_suite(name);
    for (int t : {0, 1, 2}) {
      const auto r = label_expert_episode(s, t, 0);
      ASSERT_TRUE(r.success) << name << " task " << t << ": pick an episode the expert solves";
      std::vector<int> expected;
      for (size_t k = 0; k < s.tasks[t].skill_labels().size(); ++k)
        expected.push_back(static_cast<int>(k));
      EXPECT_EQ(r.sequence, expected) << name << " task " << t;
      EXPECT_GE(r.agree, 0.85 * r.steps)
          << name << " task " << t << ": " << r.agree << " of " << r.steps << " steps";
    }
  }
}

TEST(Suites, HaveTasksAndSkills) {
  for (const auto& n : suite_names()) {
    const auto s = make_suite(n);
    EXPECT_GE(s.tasks.size(), 10u) << n;
    for (const auto& t : s.tasks) {
      EXPECT_EQ(t.skill_labels().size(), 4 * t.goals.size());
      EXPECT_FALSE(t.instruction.empty());
    }
  }
  EXPECT_THROW(make_suite("nope"), std::invalid_argument);
}

TEST(Suites, OodCombinationsAreUnseenInMulti) {
  const auto multi = make_suite("multi"), ood = make_suite("ood");
  for (const auto& t : ood.tasks)
    for (const auto& m : multi.tasks) EXPECT_NE(t.instruction, m.instruction);
}

// `eval --goal-by-goal` conditions a `multi` model on each goal of a `long` task as the
// `multi` task of that pair: the names and instructions must be the `multi` tasks' own.
TEST(Suites, LongGoalsAreMultiTasksByNameAndInstruction) {
  const auto multi = make_suite("multi"), lng = make_suite("long");
  for (const auto& t : lng.tasks) {
    ASSERT_EQ(t.goals.size(), 2u);
    for (int g = 0; g < 2; ++g) {
      const auto it = std::find_if(multi.tasks.begin(), multi.tasks.end(),
                                   [&](const Task& m) { return m.name == goal_name(t, g); });
      ASSERT_NE(it, multi.tasks.end()) << t.name << " goal " << g;
      EXPECT_EQ(it->instruction, goal_instruction(t, g));
      EXPECT_EQ(goal_name(*it, 0), it->name);
    }
    EXPECT_EQ(t.instruction, goal_instruction(t, 0) + " and then " + goal_instruction(t, 1));
  }
}

TEST(InitialStates, AreFixedAndDistinct) {
  const auto s = make_suite("multi");
  const auto a = initial_state(s, 0, 3), b = initial_state(s, 0, 3), c = initial_state(s, 0, 4);
  EXPECT_EQ(a.object_xy_yaw, b.object_xy_yaw);
  EXPECT_NE(a.object_xy_yaw, c.object_xy_yaw);
}

// LIBERO-like initial regions: across a task's states every item stays within a few
// centimetres of one place, items never overlap, and each state sits on the table.
TEST(InitialStates, StayInEachItemsRegionWithoutOverlap) {
  for (const auto& name : suite_names()) {
    const auto s = make_suite(name);
    for (size_t t = 0; t < s.tasks.size(); ++t) {
      // (x, y) of every receptacle, then every object.
      const auto positions = [&](int k) {
        const auto st = initial_state(s, static_cast<int>(t), k);
        std::vector<float> xy;
        for (const auto* v : {&st.receptacle_xy_yaw, &st.object_xy_yaw})
          for (size_t i = 0; i < v->size(); i += 3) xy.insert(xy.end(), {(*v)[i], (*v)[i + 1]});
        return xy;
      };
      const auto xy0 = positions(0);
      for (int k = 0; k < 60; ++k) {
        const auto xy = positions(k);
        ASSERT_EQ(xy.size(), xy0.size());
        for (size_t i = 0; i < xy.size(); i += 2) {
          // Two states differ by at most twice the +-2.5 cm region per axis.
          EXPECT_LE(std::fabs(xy[i] - xy0[i]), 0.0501f) << s.tasks[t].name << " state " << k;
          EXPECT_LE(std::fabs(xy[i + 1] - xy0[i + 1]), 0.0501f) << s.tasks[t].name;
          EXPECT_LE(std::fabs(xy[i]), 0.19f);
          EXPECT_GE(xy[i + 1], -0.13f);
          EXPECT_LE(xy[i + 1], 0.15f);
          for (size_t j = 0; j < i; j += 2)
            EXPECT_GT(std::hypot(xy[i] - xy[j], xy[i + 1] - xy[j + 1]), 0.05f)
                << s.tasks[t].name << " state " << k << ": items " << i / 2 << ", " << j / 2;
        }
      }
    }
  }
}

TEST(Expert, SolvesMultiTasks) {
  const auto s = make_suite("multi");
  int ok = 0, n = 0;
  for (size_t t = 0; t < s.tasks.size(); ++t)
    for (int k = 0; k < 2; ++k) {
      int steps = 0;
      const bool success = run_expert(s, static_cast<int>(t), k, &steps);
      ok += success;
      ++n;
      if (!success) ADD_FAILURE() << s.tasks[t].name << " state " << k << " failed after " << steps;
    }
  EXPECT_EQ(ok, n);
}

// Every `long` task is solvable: the expert (whose failures the collector replaces with other
// states) solves most of its first evaluation states.
TEST(Expert, SolvesLongTasks) {
  const auto s = make_suite("long");
  for (size_t t = 0; t < s.tasks.size(); ++t) {
    int solved = 0;
    for (int state = 0; state < 6; ++state) solved += run_expert(s, static_cast<int>(t), state);
    EXPECT_GE(solved, 4) << s.tasks[t].name;  // measured: 7 to 10 of the first 10 states
  }
}

// Each goal of a `long` task moves its own object: two goals on one object could never hold
// at once, and such a task could not be solved (nor collected) at all.
TEST(Suites, LongGoalsMoveDifferentObjects) {
  for (const auto& t : make_suite("long").tasks)
    EXPECT_NE(t.goals[0].object, t.goals[1].object) << t.name;
}

// Demonstrations record the expert's command and execute it with the motion noise: two seeds
// give the same labels on the same state and different executed motions.
TEST(Expert, LabelsCarryNoMotionNoise) {
  const auto s = make_suite("multi");
  SimEnv env(s.tasks[0], 0);
  env.reset(initial_state(s, 0, 0));
  ScriptedExpert a(s.tasks[0], 1, 0.05f), b(s.tasks[0], 2, 0.05f), clean(s.tasks[0], 3, 0.0f);
  int differ = 0;
  for (int step = 0; step < 20; ++step) {
    float ca[7], ra[7], cb[7], rb[7], cc[7], rc[7];
    a.act(env, ca, ra);
    b.act(env, cb, rb);
    clean.act(env, cc, rc);
    for (int i = 0; i < 7; ++i) {
      ASSERT_EQ(ca[i], cb[i]) << "step " << step << " dim " << i;
      ASSERT_EQ(ca[i], cc[i]) << "step " << step << " dim " << i;
      ASSERT_EQ(cc[i], rc[i]);  // no noise: executed is the command
    }
    for (int i = 0; i < 3; ++i) differ += ra[i] != rb[i];
    for (int i = 3; i < 7; ++i) EXPECT_EQ(ra[i], ca[i]);  // noise moves position only
    env.step(ra);
  }
  EXPECT_GT(differ, 30);
}

TEST(Env, DoingNothingDoesNotSucceed) {
  const auto s = make_suite("multi");
  SimEnv env(s.tasks[0], 0);
  env.reset(initial_state(s, 0, 0));
  const float zero[7] = {0, 0, 0, 0, 0, 0, -1};
  for (int i = 0; i < 40; ++i) env.step(zero);
  EXPECT_FALSE(env.success());
}

TEST(Env, RendersBothCameras) {
  const auto s = make_suite("multi");
  SimEnv env(s.tasks[0], 64);
  env.reset(initial_state(s, 0, 0));
  Observation o;
  env.observe(&o);
  ASSERT_EQ(o.agentview.size(), 64u * 64 * 3);
  ASSERT_EQ(o.eye_in_hand.size(), 64u * 64 * 3);
  // Not a blank frame: the scene has several distinct colours.
  long var = 0;
  for (size_t i = 3; i < o.agentview.size(); i += 3)
    var += std::abs(o.agentview[i] - o.agentview[i - 3]);
  EXPECT_GT(var, 1000);
  EXPECT_NEAR(o.joint_states[3], 1.0f, 1e-3);  // the hand starts level
}

}  // namespace
}  // namespace smodp::sim
