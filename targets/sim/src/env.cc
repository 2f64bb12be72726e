#include "smodp/sim/env.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "mujoco_load.h"
#include "renderer.h"

namespace smodp::sim {
namespace {

constexpr int kSubsteps = 25;  // 0.002 s physics steps per 0.05 s control step

double yaw_of(const mjtNum* q) {
  return std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

}  // namespace

struct SimEnv::Impl {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  Renderer renderer;
  int hand_body = -1, mocap = 0, cam_agent = -1, cam_hand = -1;
  int finger_geom[2] = {-1, -1};
  int finger_qpos[2] = {0, 0};
  int hand_qpos = 0;
  std::vector<int> obj_qpos, obj_geom, rec_body;
  std::vector<std::vector<int>> rec_geoms;
  mjtNum target_pos[3], target_quat[4];
  double gripper = kFingerOpen;

  ~Impl() {
    if (d) mj_deleteData(d);
    if (m) mj_deleteModel(m);
  }
};

SimEnv::SimEnv(const Task& task, int image_size) : task_(task), impl_(new Impl) {
  impl_->m = load_xml_string(scene_xml(task, image_size));
  impl_->d = mj_makeData(impl_->m);
  auto* m = impl_->m;
  impl_->hand_body = mj_name2id(m, mjOBJ_BODY, "hand");
  impl_->mocap = m->body_mocapid[mj_name2id(m, mjOBJ_BODY, "hand_target")];
  impl_->hand_qpos = m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "hand_free")];
  impl_->finger_geom[0] = mj_name2id(m, mjOBJ_GEOM, "finger_l");
  impl_->finger_geom[1] = mj_name2id(m, mjOBJ_GEOM, "finger_r");
  impl_->finger_qpos[0] = m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "finger_l")];
  impl_->finger_qpos[1] = m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, "finger_r")];
  impl_->cam_agent = mj_name2id(m, mjOBJ_CAMERA, "agentview");
  impl_->cam_hand = mj_name2id(m, mjOBJ_CAMERA, "eye_in_hand");
  for (size_t i = 0; i < task.objects.size(); ++i) {
    const std::string n = "obj" + std::to_string(i);
    impl_->obj_qpos.push_back(m->jnt_qposadr[mj_name2id(m, mjOBJ_JOINT, (n + "_free").c_str())]);
    impl_->obj_geom.push_back(mj_name2id(m, mjOBJ_GEOM, n.c_str()));
  }
  for (size_t i = 0; i < task.receptacles.size(); ++i) {
    const int b = mj_name2id(m, mjOBJ_BODY, ("rec" + std::to_string(i)).c_str());
    impl_->rec_body.push_back(b);
    std::vector<int> geoms;
    for (int g = 0; g < m->ngeom; ++g)
      if (m->geom_bodyid[g] == b) geoms.push_back(g);
    impl_->rec_geoms.push_back(geoms);
  }
  if (image_size > 0) impl_->renderer.init(m, image_size);
}

SimEnv::~SimEnv() = default;

void SimEnv::reset(const InitialState& s) {
  auto* m = impl_->m;
  auto* d = impl_->d;
  mj_resetData(m, d);  // also clears the warning counters step() watches
  unstable_ = false;
  // Receptacles are fixed bodies: place them through the model's body poses.
  for (size_t i = 0; i < impl_->rec_body.size(); ++i) {
    const int b = impl_->rec_body[i];
    m->body_pos[3 * b + 0] = s.receptacle_xy_yaw[3 * i + 0];
    m->body_pos[3 * b + 1] = s.receptacle_xy_yaw[3 * i + 1];
    m->body_pos[3 * b + 2] = 0.0;
    const double yaw = s.receptacle_xy_yaw[3 * i + 2];
    m->body_quat[4 * b + 0] = std::cos(yaw / 2);
    m->body_quat[4 * b + 1] = 0;
    m->body_quat[4 * b + 2] = 0;
    m->body_quat[4 * b + 3] = std::sin(yaw / 2);
  }
  for (size_t i = 0; i < impl_->obj_qpos.size(); ++i) {
    mjtNum* q = d->qpos + impl_->obj_qpos[i];
    const double yaw = s.object_xy_yaw[3 * i + 2];
    q[0] = s.object_xy_yaw[3 * i + 0];
    q[1] = s.object_xy_yaw[3 * i + 1];
    q[2] = task_.objects[i].half[2] + 0.001;
    q[3] = std::cos(yaw / 2), q[4] = 0, q[5] = 0, q[6] = std::sin(yaw / 2);
  }
  const mjtNum start[3] = {0.0, -0.05, 0.2};
  mjtNum* hq = d->qpos + impl_->hand_qpos;
  hq[0] = start[0], hq[1] = start[1], hq[2] = start[2];
  hq[3] = 1, hq[4] = hq[5] = hq[6] = 0;
  d->qpos[impl_->finger_qpos[0]] = kFingerOpen;
  d->qpos[impl_->finger_qpos[1]] = kFingerOpen;
  mju_copy3(d->mocap_pos + 3 * impl_->mocap, start);
  const mjtNum unit[4] = {1, 0, 0, 0};
  mju_copy4(d->mocap_quat + 4 * impl_->mocap, unit);
  mju_copy3(impl_->target_pos, start);
  mju_copy4(impl_->target_quat, unit);
  impl_->gripper = kFingerOpen;
  d->ctrl[0] = d->ctrl[1] = kFingerOpen;
  mj_forward(m, d);
  // Let the objects settle on the table before the first observation.
  for (int i = 0; i < 100; ++i) mj_step(m, d);
  steps_ = 0;
  held_ = 0;
}

void SimEnv::step(const float action[7]) {
  auto* m = impl_->m;
  auto* d = impl_->d;
  double a[7];
  for (int i = 0; i < 7; ++i)
    a[i] = std::isfinite(action[i]) ? std::clamp(static_cast<double>(action[i]), -1.0, 1.0) : 0.0;
  mjtNum from_pos[3], from_quat[4];
  mju_copy3(from_pos, impl_->target_pos);
  mju_copy4(from_quat, impl_->target_quat);
  // New targets: position delta in the world frame, rotation delta as a world-frame
  // axis-angle vector, both clamped to the workspace.
  const double lo[3] = {-0.3, -0.26, 0.0}, hi[3] = {0.3, 0.26, 0.35};
  for (int i = 0; i < 3; ++i)
    impl_->target_pos[i] = std::clamp(impl_->target_pos[i] + a[i] * kPositionScale, lo[i], hi[i]);
  mjtNum rv[3] = {a[3] * kRotationScale, a[4] * kRotationScale, a[5] * kRotationScale};
  const mjtNum angle = mju_norm3(rv);
  if (angle > 1e-9) {
    mjtNum axis[3] = {rv[0] / angle, rv[1] / angle, rv[2] / angle}, dq[4], nq[4];
    mju_axisAngle2Quat(dq, axis, angle);
    mju_mulQuat(nq, dq, impl_->target_quat);
    mju_normalize4(nq);
    mju_copy4(impl_->target_quat, nq);
  }
  impl_->gripper = a[6] > 0 ? 0.0 : kFingerOpen;
  d->ctrl[0] = d->ctrl[1] = impl_->gripper;
  // Interpolate the mocap target across the substeps: a jump would jerk the weld and shake
  // grasped objects loose.
  for (int s = 1; s <= kSubsteps; ++s) {
    const double w = static_cast<double>(s) / kSubsteps;
    mjtNum* mp = d->mocap_pos + 3 * impl_->mocap;
    mjtNum* mq = d->mocap_quat + 4 * impl_->mocap;
    for (int i = 0; i < 3; ++i) mp[i] = (1 - w) * from_pos[i] + w * impl_->target_pos[i];
    const double sign = mju_dot(from_quat, impl_->target_quat, 4) < 0 ? -1.0 : 1.0;
    for (int i = 0; i < 4; ++i) mq[i] = (1 - w) * from_quat[i] + w * sign * impl_->target_quat[i];
    mju_normalize4(mq);
    mj_step(m, d);
    if (d->warning[mjWARN_BADQACC].number > 0) {
      unstable_ = true;
      break;
    }
  }
  ++steps_;
  bool all = true;
  for (size_t g = 0; g < task_.goals.size(); ++g) all = all && goal_satisfied(static_cast<int>(g));
  held_ = all ? held_ + 1 : 0;
}

void SimEnv::observe(Observation* o) {
  const auto* d = impl_->d;
  o->image_size = impl_->renderer.size;
  if (impl_->renderer.ready) {
    impl_->renderer.render(impl_->m, impl_->d, impl_->cam_agent, &o->agentview);
    impl_->renderer.render(impl_->m, impl_->d, impl_->cam_hand, &o->eye_in_hand);
  }
  const mjtNum* hq = d->qpos + impl_->hand_qpos;
  for (int i = 0; i < 7; ++i) o->joint_states[i] = static_cast<float>(hq[i]);
  o->gripper_states[0] = static_cast<float>(d->qpos[impl_->finger_qpos[0]]);
  o->gripper_states[1] = static_cast<float>(d->qpos[impl_->finger_qpos[1]]);
  mjtNum vel[3];
  mjtNum q[4] = {hq[3], hq[4], hq[5], hq[6]};
  mju_quat2Vel(vel, q, 1.0);
  for (int i = 0; i < 3; ++i) o->ee_states[i] = static_cast<float>(hq[i]);
  for (int i = 0; i < 3; ++i) o->ee_states[3 + i] = static_cast<float>(vel[i]);
}

void SimEnv::hand_position(double out[3]) const {
  const mjtNum* hq = impl_->d->qpos + impl_->hand_qpos;
  for (int i = 0; i < 3; ++i) out[i] = hq[i];
}

double SimEnv::hand_yaw() const {
  return yaw_of(impl_->d->qpos + impl_->hand_qpos + 3);
}

double SimEnv::finger_opening() const {
  return impl_->d->qpos[impl_->finger_qpos[0]] + impl_->d->qpos[impl_->finger_qpos[1]];
}

void SimEnv::object_position(int i, double out[3]) const {
  const mjtNum* q = impl_->d->qpos + impl_->obj_qpos.at(static_cast<size_t>(i));
  for (int k = 0; k < 3; ++k) out[k] = q[k];
}

double SimEnv::object_yaw(int i) const {
  return yaw_of(impl_->d->qpos + impl_->obj_qpos.at(static_cast<size_t>(i)) + 3);
}

void SimEnv::receptacle_position(int i, double out[3]) const {
  const int b = impl_->rec_body.at(static_cast<size_t>(i));
  for (int k = 0; k < 3; ++k) out[k] = impl_->d->xpos[3 * b + k];
}

bool SimEnv::finger_touches_object(int i) const {
  const auto* d = impl_->d;
  const int g = impl_->obj_geom.at(static_cast<size_t>(i));
  for (int c = 0; c < d->ncon; ++c) {
    const int a = d->contact[c].geom1, b = d->contact[c].geom2;
    for (int fg : impl_->finger_geom)
      if ((a == g && b == fg) || (b == g && a == fg)) return true;
  }
  return false;
}

bool SimEnv::goal_satisfied(int goal) const {
  const Goal& gl = task_.goals.at(static_cast<size_t>(goal));
  const auto* m = impl_->m;
  const auto* d = impl_->d;
  const ObjectSpec& o = task_.objects[gl.object];
  const ReceptacleSpec& r = task_.receptacles[gl.receptacle];
  double op[3], rp[3];
  object_position(gl.object, op);
  receptacle_position(gl.receptacle, rp);
  // The object's centre in the receptacle's frame.
  const int rb = impl_->rec_body[gl.receptacle];
  const double yaw = yaw_of(m->body_quat + 4 * rb);
  const double dx = op[0] - rp[0], dy = op[1] - rp[1];
  const double lx = std::cos(yaw) * dx + std::sin(yaw) * dy;
  const double ly = -std::sin(yaw) * dx + std::cos(yaw) * dy;
  bool inside;
  if (r.kind == ReceptacleKind::kPlate)
    inside = std::hypot(lx, ly) < r.half[0];
  else
    inside = std::fabs(lx) < r.half[0] && std::fabs(ly) < r.half[1];
  if (!inside || finger_touches_object(gl.object)) return false;
  // Resting: touching the receptacle and not lifted above its surface.
  bool contact = false;
  const int og = impl_->obj_geom[gl.object];
  for (int c = 0; c < d->ncon && !contact; ++c) {
    const int a = d->contact[c].geom1, b = d->contact[c].geom2;
    for (int rg : impl_->rec_geoms[gl.receptacle])
      contact = contact || (a == og && b == rg) || (b == og && a == rg);
  }
  const double surface = r.kind == ReceptacleKind::kPad ? 0.004 : 0.008;
  const double height = op[2] - surface;
  if (r.relation() == Relation::kIn) return contact && op[2] < 0.008 + r.wall;
  return contact && height < o.half[2] + 0.02 + std::max(o.half[0], o.half[1]);
}

}  // namespace smodp::sim
