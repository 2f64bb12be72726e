// The bimanual robot: its scene, tasks and states, the environment's action convention, and
// the scripted expert on the evaluation states of every task.
#include <gtest/gtest.h>
#include <mujoco/mujoco.h>

#include <cmath>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "smodp/sim/bimanual_env.h"
#include "smodp/sim/bimanual_expert.h"

namespace smodp::sim {
namespace {

mjModel* load(const std::string& xml) {
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  mj_makeEmptyFileVFS(&vfs, "b.xml", static_cast<int>(xml.size()));
  std::copy(xml.begin(), xml.end(),
            static_cast<char*>(vfs.filedata[mj_findFileVFS(&vfs, "b.xml")]));
  char err[500] = {0};
  mjModel* m = mj_loadXML("b.xml", &vfs, err, sizeof(err));
  mj_deleteVFS(&vfs);
  EXPECT_NE(m, nullptr) << err;
  return m;
}

TEST(BimanualScene, HasFourCamerasAndFourteenPositionActuators) {
  const auto suite = make_bimanual_suite();
  for (const auto& task : suite.tasks) {
    mjModel* m = load(bimanual_scene_xml(task, 64));
    ASSERT_NE(m, nullptr);
    EXPECT_EQ(m->ncam, 4) << task.name;
    for (const char* cam : kBimanualCameras) EXPECT_GE(mj_name2id(m, mjOBJ_CAMERA, cam), 0) << cam;
    ASSERT_EQ(m->nu, kBimanualDim) << task.name;
    for (int u = 0; u < m->nu; ++u) {
      EXPECT_EQ(m->actuator_trntype[u], mjTRN_JOINT);
      EXPECT_EQ(m->actuator_biastype[u], mjBIAS_AFFINE) << "not a position actuator: " << u;
    }
    // Left arm first: 6 joints then the gripper, per arm.
    EXPECT_STREQ(mj_id2name(m, mjOBJ_ACTUATOR, 0), "left_waist");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_ACTUATOR, 6), "left_gripper");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_ACTUATOR, 7), "right_waist");
    EXPECT_STREQ(mj_id2name(m, mjOBJ_ACTUATOR, 13), "right_gripper");
    mj_deleteModel(m);
  }
}

// Contacts between geoms of kind a and b (0 other, 1 left arm link, 2 right arm link, 3 the
// table) at the joint angles `q` (name, angle), the rest at zero.
int contacts(const mjModel* m, const std::vector<std::pair<std::string, double>>& q, int a, int b) {
  mjData* d = mj_makeData(m);
  for (const auto& [name, angle] : q)
    d->qpos[m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, name.c_str())]] = angle;
  mj_forward(m, d);
  const int table = mj_name2id(m, mjOBJ_GEOM, "table_top");
  auto kind = [&](int g) {
    if (g == table) return 3;
    return m->geom_contype[g] == 2 ? 1 : m->geom_contype[g] == 4 ? 2 : 0;
  };
  int n = 0;
  for (int i = 0; i < d->ncon; ++i) {
    const int k1 = kind(d->contact[i].geom1), k2 = kind(d->contact[i].geom2);
    n += (k1 == a && k2 == b) || (k1 == b && k2 == a);
  }
  mj_deleteData(d);
  return n;
}

// The arms' links are solid: a forearm pressed down meets the table, and forearms reaching
// across the table meet each other, while an arm's own links never touch each other.
TEST(BimanualScene, ArmLinksCollideWithTheTableAndTheOtherArm) {
  const auto suite = make_bimanual_suite();
  mjModel* m = load(bimanual_scene_xml(suite.tasks[2], 0));
  ASSERT_NE(m, nullptr);
  // Shoulder tilted far forward: the forearm points down into the table.
  EXPECT_GT(contacts(m, {{"left_shoulder", 1.9}}, 1, 3), 0);
  EXPECT_EQ(contacts(m, {}, 1, 3), 0);  // resting upright
  // Both upper arms tilted forward, forearms level: they overlap above the table's centre.
  const std::vector<std::pair<std::string, double>> reach = {
      {"left_shoulder", 0.9}, {"left_elbow", -0.9}, {"right_shoulder", 0.9}, {"right_elbow", -0.9}};
  EXPECT_GT(contacts(m, reach, 1, 2), 0);
  EXPECT_EQ(contacts(m, {}, 1, 2), 0);
  for (int g1 = 0; g1 < m->ngeom; ++g1)
    for (int g2 = 0; g2 < m->ngeom; ++g2)
      if (m->geom_contype[g1] == m->geom_contype[g2] && (m->geom_contype[g1] & 6))
        EXPECT_EQ(m->geom_contype[g1] & m->geom_conaffinity[g2], 0) << g1 << " " << g2;
  mj_deleteModel(m);
}

TEST(BimanualScene, RendersFourDifferentViews) {
  const auto suite = make_bimanual_suite();
  BimanualEnv env(suite.tasks[2], 32);
  env.reset(bimanual_initial_state(suite, 2, 0));
  BimanualObservation o;
  env.observe(&o);
  EXPECT_EQ(o.image_size, 32);
  for (int c = 0; c < 4; ++c) {
    ASSERT_EQ(o.images[c].size(), 32u * 32 * 3);
    EXPECT_GT(std::set<uint8_t>(o.images[c].begin(), o.images[c].end()).size(), 8u) << c;
    for (int d = 0; d < c; ++d) EXPECT_NE(o.images[c], o.images[d]) << c << " " << d;
  }
}

TEST(BimanualTasks, HaveInstructionsSkillsAndDistinctSeededStates) {
  const auto suite = make_bimanual_suite();
  std::set<std::string> names;
  for (const auto& t : suite.tasks) names.insert(t.name);
  for (const char* n : {"transfer_red_cube", "insert_peg_into_socket", "hand_over_red_cube",
                        "hand_over_green_cube", "hand_over_blue_cube"})
    EXPECT_EQ(names.count(n), 1u) << n;
  EXPECT_THROW(make_bimanual_suite("multi"), std::invalid_argument);
  for (size_t t = 0; t < suite.tasks.size(); ++t) {
    EXPECT_FALSE(suite.tasks[t].instruction.empty());
    EXPECT_EQ(suite.tasks[t].skill_labels().size(), 4u);
    const auto a = bimanual_initial_state(suite, static_cast<int>(t), 3);
    EXPECT_EQ(a.xy_yaw, bimanual_initial_state(suite, static_cast<int>(t), 3).xy_yaw);
    EXPECT_NE(a.xy_yaw, bimanual_initial_state(suite, static_cast<int>(t), 4).xy_yaw);
    EXPECT_NE(a.xy_yaw, bimanual_initial_state(suite, static_cast<int>(t), 53).xy_yaw);
  }
}

// The three hand-over tasks share a scene; which cube stands where varies between states, so
// only the instruction says which cube to hand over.
TEST(BimanualTasks, CubeToHandOverIsNamedOnlyByTheInstruction) {
  const auto suite = make_bimanual_suite();
  const BimanualTask& red = suite.tasks[2];
  EXPECT_EQ(red.items[red.object].name, "red cube");
  EXPECT_EQ(suite.tasks[3].items[suite.tasks[3].object].name, "green cube");
  EXPECT_EQ(red.items.size(), suite.tasks[3].items.size());
  std::set<int> slots;  // the red cube's row position (-1, 0, 1) over states
  for (int e = 0; e < 20; ++e) {
    const auto s = bimanual_initial_state(suite, 2, e);
    slots.insert(static_cast<int>(std::lround(s.xy_yaw[3 * red.object + 1] / 0.12f)));
  }
  EXPECT_EQ(slots.size(), 3u);
}

TEST(BimanualEnv, HoldsItsPoseAndDoingNothingDoesNotSucceed) {
  const auto suite = make_bimanual_suite();
  BimanualEnv env(suite.tasks[0], 0);
  env.reset(bimanual_initial_state(suite, 0, 0));
  double home[kArmJoints], q[kArmJoints];
  BimanualEnv::home_joints(home);
  float hold[kBimanualDim];
  for (int a = 0; a < 2; ++a) {
    for (int j = 0; j < kArmJoints; ++j) hold[7 * a + j] = static_cast<float>(home[j]);
    hold[7 * a + 6] = 1.0f;
  }
  hold[3] = NAN;  // keeps the previous target
  while (!env.done()) env.step(hold);
  EXPECT_FALSE(env.success());
  EXPECT_FALSE(env.unstable());
  EXPECT_EQ(env.steps(), suite.tasks[0].max_steps);
  for (int a = 0; a < 2; ++a) {
    env.arm_joints(a, q);
    for (int j = 0; j < kArmJoints; ++j) EXPECT_NEAR(q[j], home[j], 0.02) << a << " " << j;
  }
  BimanualObservation o;
  env.observe(&o);
  EXPECT_NEAR(o.qpos[6], 1.0f, 0.02f);  // grippers open, normalised
  EXPECT_NEAR(o.qpos[13], 1.0f, 0.02f);
}

TEST(BimanualEnv, InverseKinematicsReachesATopDownPose) {
  const auto suite = make_bimanual_suite();
  BimanualEnv env(suite.tasks[0], 0);
  env.reset(bimanual_initial_state(suite, 0, 0));
  for (int arm : {kLeftArm, kRightArm}) {
    const double side = arm == kLeftArm ? -1 : 1;
    const double pos[3] = {side * 0.2, 0.08, 0.05};
    const double mat[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0};  // x down, y along y
    double q0[kArmJoints], q[kArmJoints];
    env.arm_joints(arm, q0);
    EXPECT_LT(env.solve_ik(arm, pos, mat, q0, q), 1e-3) << arm;
  }
}

// The expert finishes the evaluation states of every task (the test keeps to 20 of them).
TEST(BimanualExpert, SolvesEvaluationStatesOfEveryTask) {
  const auto suite = make_bimanual_suite();
  for (size_t t = 0; t < suite.tasks.size(); ++t) {
    int solved = 0, states = 20;
    for (int e = 0; e < states; ++e) {
      BimanualEnv env(suite.tasks[t], 0);
      env.reset(bimanual_initial_state(suite, static_cast<int>(t), e));
      BimanualExpert expert(suite.tasks[t], static_cast<uint64_t>(e));
      float a[kBimanualDim], run[kBimanualDim];
      int skill = 0;
      bool in_order = true;
      while (!env.done()) {
        expert.act(env, a, run);
        in_order = in_order && (expert.skill() == skill || expert.skill() == skill + 1);
        skill = expert.skill();
        env.step(run);
      }
      EXPECT_TRUE(in_order) << suite.tasks[t].name << " state " << e;
      EXPECT_EQ(skill, 3) << suite.tasks[t].name << " state " << e;
      solved += env.success();
    }
    EXPECT_GE(solved, states * 9 / 10) << suite.tasks[t].name;
  }
}

// A hand-over counts only once the cube rests on the pad, released: not while the receiver
// still holds it down on the pad, as it does for a few steps before letting go.
TEST(BimanualExpert, HandOverSucceedsOnlyAfterTheRelease) {
  const auto suite = make_bimanual_suite();
  const BimanualTask& task = suite.tasks[2];
  const int receiver = 1 - task.giver;
  BimanualEnv env(task, 0);
  env.reset(bimanual_initial_state(suite, 2, 1));
  BimanualExpert expert(task, 1);
  float a[kBimanualDim], run[kBimanualDim];
  int held_on_pad = 0;
  double cube[3], pad[3];
  env.item_pose(task.pad, pad, nullptr);
  while (!env.done()) {
    expert.act(env, a, run);
    env.step(run);
    env.item_pose(task.object, cube, nullptr);
    const bool on_pad =
        std::fabs(cube[0] - pad[0]) < 0.04 && std::fabs(cube[1] - pad[1]) < 0.04 && cube[2] < 0.036;
    if (on_pad && env.finger_touches(receiver, task.object)) {
      ++held_on_pad;
      EXPECT_FALSE(env.goal_satisfied()) << "step " << env.steps();
    }
  }
  EXPECT_GT(held_on_pad, 3);
  EXPECT_TRUE(env.success());
  EXPECT_FALSE(env.finger_touches(receiver, task.object));
}

}  // namespace
}  // namespace smodp::sim
