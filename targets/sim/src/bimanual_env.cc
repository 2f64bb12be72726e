#include "smodp/sim/bimanual_env.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "bimanual_geometry.h"
#include "mujoco_load.h"
#include "renderer.h"

namespace smodp::sim {
namespace {

namespace g = bimanual_geometry;
constexpr int kSubsteps = 10;  // 0.002 s physics steps per 0.02 s control step
constexpr const char* kArmPrefix[2] = {"left", "right"};
constexpr const char* kJointNames[kArmJoints] = {"waist",        "shoulder",    "elbow",
                                                 "forearm_roll", "wrist_pitch", "wrist_roll"};

// How high an item's centre rests above the table.
double rest_height(BimanualItemKind k) {
  switch (k) {
    case BimanualItemKind::kCube:
      return g::kCubeHalf;
    case BimanualItemKind::kPeg:
      return g::kPegHalf;
    case BimanualItemKind::kSocket:
      return g::kSocketOuter;
    case BimanualItemKind::kPad:
      break;
  }
  return 0.0;
}

}  // namespace

struct BimanualEnv::Impl {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  mjData* scratch = nullptr;  // inverse kinematics works on this copy
  Renderer renderer;
  int joint_qpos[2][kArmJoints], joint_dof[2][kArmJoints];
  double joint_lo[2][kArmJoints], joint_hi[2][kArmJoints];
  int finger_qpos[2], finger_dof[2];
  int site[2];
  int hand_geoms[2][3];  // palm, finger a, finger b
  int camera[4];
  std::vector<int> item_body, item_qpos;  // qpos -1 for the fixed pad
  std::vector<std::vector<int>> item_geoms;
  float target[kBimanualDim];

  ~Impl() {
    if (scratch) mj_deleteData(scratch);
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }
  int id(mjtObj type, const std::string& name) const {
    const int i = mj_name2id(m, type, name.c_str());
    if (i < 0) throw std::runtime_error("bimanual scene: no " + name);
    return i;
  }
};

void BimanualEnv::home_joints(double q[kArmJoints]) {
  // Upper arm leaning back, forearm nearly level, gripper pointing straight down.
  const double shoulder = -0.3, elbow = 0.5;
  const double home[kArmJoints] = {0, shoulder, elbow, 0, M_PI / 2 - shoulder - elbow, 0};
  std::copy(home, home + kArmJoints, q);
}

BimanualEnv::BimanualEnv(const BimanualTask& task, int image_size) : task_(task), impl_(new Impl) {
  auto& I = *impl_;
  I.m = load_xml_string(bimanual_scene_xml(task, image_size));
  I.d = mj_makeData(I.m);
  I.scratch = mj_makeData(I.m);
  const mjModel* m = I.m;
  for (int a = 0; a < 2; ++a) {
    const std::string p = kArmPrefix[a];
    for (int j = 0; j < kArmJoints; ++j) {
      const int jid = I.id(mjOBJ_JOINT, p + "_" + kJointNames[j]);
      I.joint_qpos[a][j] = m->jnt_qposadr[jid];
      I.joint_dof[a][j] = m->jnt_dofadr[jid];
      I.joint_lo[a][j] = m->jnt_range[2 * jid];
      I.joint_hi[a][j] = m->jnt_range[2 * jid + 1];
    }
    const int fj = I.id(mjOBJ_JOINT, p + "_finger_a");
    I.finger_qpos[a] = m->jnt_qposadr[fj];
    I.finger_dof[a] = m->jnt_dofadr[fj];
    I.site[a] = I.id(mjOBJ_SITE, p + "_grip");
    I.hand_geoms[a][0] = I.id(mjOBJ_GEOM, p + "_palm");
    I.hand_geoms[a][1] = I.id(mjOBJ_GEOM, p + "_finger_a");
    I.hand_geoms[a][2] = I.id(mjOBJ_GEOM, p + "_finger_b");
  }
  for (int c = 0; c < 4; ++c) I.camera[c] = I.id(mjOBJ_CAMERA, kBimanualCameras[c]);
  for (size_t i = 0; i < task.items.size(); ++i) {
    const std::string n = "item" + std::to_string(i);
    const int b = I.id(mjOBJ_BODY, n);
    I.item_body.push_back(b);
    I.item_qpos.push_back(task.items[i].kind == BimanualItemKind::kPad
                              ? -1
                              : m->jnt_qposadr[I.id(mjOBJ_JOINT, n + "_free")]);
    std::vector<int> geoms;
    for (int gi = 0; gi < m->ngeom; ++gi)
      if (m->geom_bodyid[gi] == b) geoms.push_back(gi);
    I.item_geoms.push_back(geoms);
  }
  if (image_size > 0) I.renderer.init(m, image_size);
}

BimanualEnv::~BimanualEnv() = default;

void BimanualEnv::reset(const BimanualState& s) {
  auto& I = *impl_;
  mjModel* m = I.m;
  mjData* d = I.d;
  mj_resetData(m, d);
  unstable_ = false;
  if (s.xy_yaw.size() != 3 * task_.items.size())
    throw std::invalid_argument("bimanual reset: the state does not fit task " + task_.name);
  for (size_t i = 0; i < task_.items.size(); ++i) {
    const double x = s.xy_yaw[3 * i], y = s.xy_yaw[3 * i + 1], yaw = s.xy_yaw[3 * i + 2];
    const double quat[4] = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
    if (I.item_qpos[i] < 0) {  // the fixed pad: placed through the model's body pose
      const int b = I.item_body[i];
      m->body_pos[3 * b] = x, m->body_pos[3 * b + 1] = y, m->body_pos[3 * b + 2] = 0;
      std::copy(quat, quat + 4, m->body_quat + 4 * b);
      continue;
    }
    mjtNum* q = d->qpos + I.item_qpos[i];
    q[0] = x, q[1] = y, q[2] = rest_height(task_.items[i].kind) + 0.001;
    std::copy(quat, quat + 4, q + 3);
  }
  double home[kArmJoints];
  home_joints(home);
  for (int a = 0; a < 2; ++a) {
    for (int j = 0; j < kArmJoints; ++j) {
      d->qpos[I.joint_qpos[a][j]] = home[j];
      I.target[7 * a + j] = static_cast<float>(home[j]);
    }
    d->qpos[I.finger_qpos[a]] = kBimanualFingerTravel;
    d->qpos[I.finger_qpos[a] + 1] = kBimanualFingerTravel;  // finger b follows finger a
    I.target[7 * a + 6] = 1.0f;
  }
  for (int k = 0; k < kBimanualDim; ++k)
    d->ctrl[k] = k % 7 == 6 ? I.target[k] * kBimanualFingerTravel : I.target[k];
  mj_forward(m, d);
  for (int i = 0; i < 50; ++i) mj_step(m, d);  // the items settle before the first frame
  steps_ = 0;
  held_ = 0;
}

void BimanualEnv::step(const float action[kBimanualDim]) {
  auto& I = *impl_;
  for (int a = 0; a < 2; ++a) {
    for (int k = 0; k < 7; ++k) {
      const float v = action[7 * a + k];
      if (!std::isfinite(v)) continue;
      float& t = I.target[7 * a + k];
      t = k < kArmJoints
              ? static_cast<float>(std::clamp<double>(v, I.joint_lo[a][k], I.joint_hi[a][k]))
              : std::clamp(v, 0.0f, 1.0f);
    }
  }
  for (int k = 0; k < kBimanualDim; ++k)
    I.d->ctrl[k] = k % 7 == 6 ? I.target[k] * kBimanualFingerTravel : I.target[k];
  for (int s = 0; s < kSubsteps; ++s) {
    mj_step(I.m, I.d);
    if (I.d->warning[mjWARN_BADQACC].number > 0) {
      unstable_ = true;
      break;
    }
  }
  ++steps_;
  held_ = goal_satisfied() ? held_ + 1 : 0;
}

void BimanualEnv::observe(BimanualObservation* o) {
  auto& I = *impl_;
  o->image_size = I.renderer.size;
  if (I.renderer.ready)
    for (int c = 0; c < 4; ++c) I.renderer.render(I.m, I.d, I.camera[c], &o->images[c]);
  for (int a = 0; a < 2; ++a) {
    for (int j = 0; j < kArmJoints; ++j) {
      o->qpos[7 * a + j] = static_cast<float>(I.d->qpos[I.joint_qpos[a][j]]);
      o->qvel[7 * a + j] = static_cast<float>(I.d->qvel[I.joint_dof[a][j]]);
    }
    o->qpos[7 * a + 6] = static_cast<float>(I.d->qpos[I.finger_qpos[a]] / kBimanualFingerTravel);
    o->qvel[7 * a + 6] = static_cast<float>(I.d->qvel[I.finger_dof[a]] / kBimanualFingerTravel);
  }
}

void BimanualEnv::item_pose(int item, double pos[3], double mat[9]) const {
  const int b = impl_->item_body.at(static_cast<size_t>(item));
  std::copy(impl_->d->xpos + 3 * b, impl_->d->xpos + 3 * b + 3, pos);
  if (mat) std::copy(impl_->d->xmat + 9 * b, impl_->d->xmat + 9 * b + 9, mat);
}

void BimanualEnv::grip_pose(int arm, double pos[3], double mat[9]) const {
  const int s = impl_->site[arm];
  std::copy(impl_->d->site_xpos + 3 * s, impl_->d->site_xpos + 3 * s + 3, pos);
  if (mat) std::copy(impl_->d->site_xmat + 9 * s, impl_->d->site_xmat + 9 * s + 9, mat);
}

void BimanualEnv::arm_joints(int arm, double q[kArmJoints]) const {
  for (int j = 0; j < kArmJoints; ++j) q[j] = impl_->d->qpos[impl_->joint_qpos[arm][j]];
}

bool BimanualEnv::finger_touches(int arm, int item) const {
  const auto& I = *impl_;
  const auto& ig = I.item_geoms.at(static_cast<size_t>(item));
  for (int c = 0; c < I.d->ncon; ++c) {
    const int a = I.d->contact[c].geom1, b = I.d->contact[c].geom2;
    for (int h : I.hand_geoms[arm])
      for (int o : ig)
        if ((a == h && b == o) || (a == o && b == h)) return true;
  }
  return false;
}

bool BimanualEnv::goal_satisfied() const {
  if (task_.kind == BimanualTaskKind::kHandOver) {
    // The cube rests on the pad, released by both grippers.
    double c[3], p[3];
    item_pose(task_.object, c, nullptr);
    item_pose(task_.pad, p, nullptr);
    const bool over = std::fabs(c[0] - p[0]) < g::kPadHalf && std::fabs(c[1] - p[1]) < g::kPadHalf;
    const bool resting = c[2] < g::kPadThickness + g::kCubeHalf + 0.008;
    return over && resting && !finger_touches(kLeftArm, task_.object) &&
           !finger_touches(kRightArm, task_.object);
  }
  // The peg's leading end is inside the socket's hollow, at least 1.5 cm deep: the peg's ends
  // in the socket's frame (either end may lead, both are alike).
  double pp[3], pm[9], sp[3], sm[9];
  item_pose(task_.peg, pp, pm);
  item_pose(task_.socket, sp, sm);
  for (double sign : {-1.0, 1.0}) {
    double tip[3], local[3];
    for (int k = 0; k < 3; ++k) tip[k] = pp[k] + sign * g::kPegHalfLength * pm[3 * k] - sp[k];
    for (int k = 0; k < 3; ++k) local[k] = sm[k] * tip[0] + sm[3 + k] * tip[1] + sm[6 + k] * tip[2];
    const double depth = g::kSocketHalfLength - std::fabs(local[0]);
    if (depth > 0.015 && std::fabs(local[1]) < g::kSocketInner &&
        std::fabs(local[2]) < g::kSocketInner)
      return true;
  }
  return false;
}

double BimanualEnv::solve_ik(int arm, const double pos[3], const double mat[9],
                             const double q_start[kArmJoints], double q_out[kArmJoints]) const {
  const auto& I = *impl_;
  const mjModel* m = I.m;
  mjData* s = I.scratch;
  // Only this arm's chain moves the site, so the rest of the scratch state does not matter.
  double q[kArmJoints];
  std::copy(q_start, q_start + kArmJoints, q);
  mjtNum target_quat[4], site_quat[4], inv[4], diff[4];
  mju_mat2Quat(target_quat, mat);
  std::vector<mjtNum> jacp(3 * m->nv), jacr(3 * m->nv);
  double pos_err = 1e9;
  constexpr double kDamping = 0.02;   // keeps steps bounded near singular poses
  constexpr double kRotWeight = 0.3;  // metres per radian: position matters most
  for (int it = 0; it < 40; ++it) {
    for (int j = 0; j < kArmJoints; ++j) s->qpos[I.joint_qpos[arm][j]] = q[j];
    mj_kinematics(m, s);
    mj_comPos(m, s);
    const mjtNum* sp = s->site_xpos + 3 * I.site[arm];
    mju_mat2Quat(site_quat, s->site_xmat + 9 * I.site[arm]);
    double e[6];
    for (int k = 0; k < 3; ++k) e[k] = pos[k] - sp[k];
    // The rotation from the site's orientation to the target's, in the world frame.
    mju_negQuat(inv, site_quat);
    mju_mulQuat(diff, target_quat, inv);
    if (diff[0] < 0)
      for (double& v : diff) v = -v;
    mju_quat2Vel(e + 3, diff, 1.0);
    pos_err = std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    const double rot_err = std::sqrt(e[3] * e[3] + e[4] * e[4] + e[5] * e[5]);
    if (pos_err < 2e-4 && rot_err < 2e-3) break;
    for (int k = 3; k < 6; ++k) e[k] *= kRotWeight;
    mj_jacSite(m, s, jacp.data(), jacr.data(), I.site[arm]);
    double J[6][kArmJoints];
    for (int j = 0; j < kArmJoints; ++j) {
      const int dof = I.joint_dof[arm][j];
      for (int k = 0; k < 3; ++k) {
        J[k][j] = jacp[k * m->nv + dof];
        J[3 + k][j] = kRotWeight * jacr[k * m->nv + dof];
      }
    }
    // dq = J^T (J J^T + lambda^2 I)^-1 e
    mjtNum A[36], y[6];
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) {
        double v = r == c ? kDamping * kDamping : 0.0;
        for (int j = 0; j < kArmJoints; ++j) v += J[r][j] * J[c][j];
        A[6 * r + c] = v;
      }
    mju_cholFactor(A, 6, 1e-12);
    mju_cholSolve(y, A, e, 6);
    for (int j = 0; j < kArmJoints; ++j) {
      double dq = 0;
      for (int r = 0; r < 6; ++r) dq += J[r][j] * y[r];
      q[j] = std::clamp(q[j] + std::clamp(dq, -0.3, 0.3), I.joint_lo[arm][j], I.joint_hi[arm][j]);
    }
  }
  std::copy(q, q + kArmJoints, q_out);
  return pos_err;
}

}  // namespace smodp::sim
