// The MJCF of a bimanual scene, written here: a table, two 6-DoF arms of this project's own
// design facing each other along x (bases at x = -/+0.40), four cameras and the task's items.
#include <cmath>
#include <string>

#include "bimanual_geometry.h"
#include "mjcf.h"
#include "smodp/sim/bimanual_env.h"

namespace smodp::sim {
namespace {

using mjcf::f;
using mjcf::rgba;
namespace g = bimanual_geometry;
// The roll joints turn a full turn either way, so a path of the gripper never ends at a stop.
constexpr double kRollRange = 2 * M_PI;

// MJCF's xyaxes of a camera at `p` looking at `t`, image x to the right of the view and
// image y towards `up`.
std::string look_at(const double p[3], const double t[3], const double up[3]) {
  double fw[3] = {t[0] - p[0], t[1] - p[1], t[2] - p[2]};
  const double n = std::sqrt(fw[0] * fw[0] + fw[1] * fw[1] + fw[2] * fw[2]);
  for (double& v : fw) v /= n;
  double x[3] = {fw[1] * up[2] - fw[2] * up[1], fw[2] * up[0] - fw[0] * up[2],
                 fw[0] * up[1] - fw[1] * up[0]};
  const double nx = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
  for (double& v : x) v /= nx;
  const double y[3] = {x[1] * fw[2] - x[2] * fw[1], x[2] * fw[0] - x[0] * fw[2],
                       x[0] * fw[1] - x[1] * fw[0]};
  return f("%.4f %.4f %.4f ", x[0], x[1], x[2]) + f("%.4f %.4f %.4f", y[0], y[1], y[2]);
}

std::string world_camera(const char* name, const double p[3], const double t[3], double fovy) {
  const double up[3] = {0, 0, 1};
  return std::string("    <camera name=\"") + name + "\" pos=\"" +
         f("%.3f %.3f %.3f", p[0], p[1], p[2]) + "\" xyaxes=\"" + look_at(p, t, up) + "\" fovy=\"" +
         f("%.0f", fovy) + "\"/>\n";
}

std::string hinge(const std::string& name, const char* axis, double lo, double hi) {
  return "<joint name=\"" + name + "\" axis=\"" + axis + "\" range=\"" + f("%.3f %.3f", lo, hi) +
         "\"/>";
}

// The gripper: a palm, two fingers on slide joints closing along the gripper's y axis (the
// second follows the first through an equality), the grasp site and the wrist camera.
std::string gripper(const std::string& p) {
  const double up[3] = {0, 0, 1}, cam[3] = {-0.01, 0, 0.06}, at[3] = {g::kSiteX + 0.02, 0, 0};
  std::string s;
  s += "              <geom name=\"" + p + "_palm\" type=\"box\" size=\"" +
       f("%.3f 0.048 0.016", g::kPalmDepth / 2) + "\" pos=\"" + f("%.3f 0 0", g::kPalmDepth / 2) +
       "\" class=\"hand\"/>\n";
  s += "              <site name=\"" + p + "_grip\" pos=\"" + f("%.3f 0 0", g::kSiteX) +
       "\" size=\"0.004\" rgba=\"1 1 1 0\"/>\n";
  s += "              <camera name=\"cam_" + p + "_wrist\" pos=\"" +
       f("%.3f %.3f %.3f", cam[0], cam[1], cam[2]) + "\" xyaxes=\"" + look_at(cam, at, up) +
       "\" fovy=\"80\"/>\n";
  const double cx = g::kPalmDepth + g::kFingerHalfLength;
  for (int k = 0; k < 2; ++k) {
    const std::string n = p + (k == 0 ? "_finger_a" : "_finger_b");
    const double sign = k == 0 ? 1 : -1;
    s += "              <body name=\"" + n + "\" pos=\"" + f("%.3f 0 0", cx) + "\">\n";
    s += "                <joint name=\"" + n + "\" type=\"slide\" axis=\"" + f("0 %.0f 0", sign) +
         "\" range=\"" + f("0 %.3f", kBimanualFingerTravel) +
         "\" damping=\"3\" armature=\"0.01\"/>\n";
    s += "                <geom name=\"" + n + "\" type=\"box\" size=\"" +
         f("%.3f %.3f %.3f", g::kFingerHalfLength, g::kFingerHalfThickness, g::kFingerHalfWidth) +
         "\" pos=\"" + f("0 %.4f 0", sign * g::kFingerHalfThickness) +
         "\" mass=\"0.02\" friction=\"2 0.02 0.002\" class=\"hand\"/>\n";
    s += "              </body>\n";
  }
  return s;
}

// One arm. Its base frame faces +x (the left arm) or is turned half a turn (the right arm);
// at zero angles the upper arm stands up and the forearm and gripper point forward.
std::string arm(int which) {
  const std::string p = which == kLeftArm ? "left" : "right";
  const double bx = which == kLeftArm ? -g::kBaseX : g::kBaseX;
  const char* quat = which == kLeftArm ? "1 0 0 0" : "0 0 0 1";
  // The links collide with the table, the items, the grippers and the other arm's links, not
  // with the links of their own arm (those only meet at joint limits).
  const std::string cls = which == kLeftArm ? "link" : "link_right";
  std::string s;
  s += "    <body name=\"" + p + "_base\" pos=\"" + f("%.3f 0 0", bx) + "\" quat=\"" + quat +
       "\" childclass=\"" + cls + "\">\n";
  s +=
      "      <geom type=\"cylinder\" size=\"0.05 0.03\" pos=\"0 0 0.03\" class=\"" + cls + "\"/>\n";
  s += "      <body name=\"" + p + "_waist_link\" pos=\"0 0 0.06\">\n";
  s += "        " + hinge(p + "_waist", "0 0 1", -2.8, 2.8) + "\n";
  s += "        <geom type=\"cylinder\" size=\"0.035 0.02\" pos=\"0 0 0.02\" class=\"" + cls +
       "\"/>\n";
  s += "        <body name=\"" + p + "_upper_arm\" pos=\"" + f("0 0 %.3f", g::kShoulderZ - 0.06) +
       "\">\n";
  s += "          " + hinge(p + "_shoulder", "0 1 0", -1.9, 1.9) + "\n";
  s += "          <geom type=\"capsule\" fromto=\"" + f("0 0 0 0 0 %.3f", g::kUpperArm) +
       "\" size=\"0.022\" class=\"" + cls + "\"/>\n";
  s += "          <body name=\"" + p + "_forearm\" pos=\"" + f("0 0 %.3f", g::kUpperArm) + "\">\n";
  s += "            " + hinge(p + "_elbow", "0 1 0", -1.2, 2.9) + "\n";
  s += "            <geom type=\"capsule\" fromto=\"" + f("0 0 0 %.3f 0 0", g::kForearm / 2) +
       "\" size=\"0.02\" class=\"" + cls + "\"/>\n";
  s += "            <body name=\"" + p + "_forearm_roll_link\" pos=\"" +
       f("%.3f 0 0", g::kForearm / 2) + "\">\n";
  s += "              " + hinge(p + "_forearm_roll", "1 0 0", -kRollRange, kRollRange) + "\n";
  s += "              <geom type=\"capsule\" fromto=\"" + f("0 0 0 %.3f 0 0", g::kForearm / 2) +
       "\" size=\"0.018\" class=\"" + cls + "\"/>\n";
  s += "              <body name=\"" + p + "_wrist\" pos=\"" + f("%.3f 0 0", g::kForearm / 2) +
       "\">\n";
  s += "                " + hinge(p + "_wrist_pitch", "0 1 0", -2.2, 2.2) + "\n";
  s += "                <geom type=\"capsule\" fromto=\"" + f("0 0 0 %.3f 0 0", g::kWrist) +
       "\" size=\"0.016\" class=\"" + cls + "\"/>\n";
  s += "                <body name=\"" + p + "_gripper\" pos=\"" + f("%.3f 0 0", g::kWrist) +
       "\">\n";
  s += "                  " + hinge(p + "_wrist_roll", "1 0 0", -kRollRange, kRollRange) + "\n";
  std::string grip = gripper(p);
  // Indent the gripper two more levels than gripper() writes it.
  for (size_t i = 0; i < grip.size(); i = grip.find('\n', i) + 1) grip.insert(i, "  ");
  s += grip;
  s += "                </body>\n              </body>\n            </body>\n          </body>\n"
       "        </body>\n      </body>\n    </body>\n";
  return s;
}

std::string item_body(int i, const BimanualItem& it) {
  const std::string n = "item" + std::to_string(i);
  const std::string col = rgba(it.rgba);
  std::string s = "    <body name=\"" + n + "\" pos=\"0 0 0.1\">\n";
  if (it.kind != BimanualItemKind::kPad) s += "      <freejoint name=\"" + n + "_free\"/>\n";
  switch (it.kind) {
    case BimanualItemKind::kCube:
      s += "      <geom name=\"" + n + "\" type=\"box\" size=\"" +
           f("%.3f %.3f %.3f", g::kCubeHalf, g::kCubeHalf, g::kCubeHalf) +
           "\" mass=\"0.04\" friction=\"1.5 0.02 0.002\" rgba=\"" + col + "\"/>\n";
      break;
    case BimanualItemKind::kPeg:
      s += "      <geom name=\"" + n + "\" type=\"box\" size=\"" +
           f("%.3f %.3f %.3f", g::kPegHalfLength, g::kPegHalf, g::kPegHalf) +
           "\" mass=\"0.02\" friction=\"1.5 0.02 0.002\" rgba=\"" + col + "\"/>\n";
      break;
    case BimanualItemKind::kSocket: {
      // A square tube along x: walls at +-y (where a gripper holds it) and at +-z.
      const double in = g::kSocketInner, t = g::kSocketWall, L = g::kSocketHalfLength;
      const double c = in + t / 2;
      const std::string sides[4][2] = {{f("0 %.4f 0", c), f("%.4f %.4f %.4f", L, t / 2, in + t)},
                                       {f("0 %.4f 0", -c), f("%.4f %.4f %.4f", L, t / 2, in + t)},
                                       {f("0 0 %.4f", c), f("%.4f %.4f %.4f", L, in, t / 2)},
                                       {f("0 0 %.4f", -c), f("%.4f %.4f %.4f", L, in, t / 2)}};
      for (int k = 0; k < 4; ++k)
        s += "      <geom name=\"" + n + (k == 0 ? "" : "_wall" + std::to_string(k)) +
             "\" type=\"box\" size=\"" + sides[k][1] + "\" pos=\"" + sides[k][0] +
             "\" mass=\"0.02\" friction=\"1.5 0.02 0.002\" rgba=\"" + col + "\"/>\n";
      break;
    }
    case BimanualItemKind::kPad:
      s += "      <geom name=\"" + n + "\" type=\"box\" size=\"" +
           f("%.3f %.3f %.4f", g::kPadHalf, g::kPadHalf, g::kPadThickness / 2) + "\" pos=\"0 0 " +
           f("%.4f", g::kPadThickness / 2) + "\" rgba=\"" + col + "\"/>\n";
      break;
  }
  return s + "    </body>\n";
}

}  // namespace

std::string bimanual_scene_xml(const BimanualTask& task, int image_size) {
  std::string x = "<mujoco model=\"smodp_bimanual_" + task.name + "\">\n";
  x += "  <compiler angle=\"radian\" autolimits=\"true\"/>\n";
  // 2 ms physics steps, 10 per 50 Hz control step; elliptic cones and no-slip iterations keep
  // a held object from creeping out of the fingers, as in the single-arm scene.
  x += "  <option timestep=\"0.002\" cone=\"elliptic\" impratio=\"10\" noslip_iterations=\"3\"/>\n";
  x += mjcf::visual(image_size);
  // Every geom collides; the links of one arm not with each other (contype/conaffinity bits:
  // 1 everything else, 2 the left arm's links, 4 the right arm's).
  x += "  <default>\n    <geom condim=\"4\" solref=\"0.005 1\" friction=\"1 0.01 0.001\"/>\n"
       "    <position kp=\"600\"/>\n"
       "    <default class=\"link\">\n      <joint damping=\"30\" armature=\"0.05\"/>\n"
       "      <geom contype=\"2\" conaffinity=\"5\" mass=\"0.15\" rgba=\"0.3 0.3 0.33 1\"/>\n"
       "      <default class=\"link_right\">\n        <geom contype=\"4\" conaffinity=\"3\"/>\n"
       "      </default>\n    </default>\n"
       "    <default class=\"hand\">\n      <geom mass=\"0.05\" rgba=\"0.18 0.18 0.2 1\"/>\n"
       "    </default>\n  </default>\n";
  x += "  <worldbody>\n";
  x += "    <light pos=\"0 -0.3 1.4\" dir=\"0 0.2 -1\" castshadow=\"false\" diffuse=\"0.5 0.5 "
       "0.5\"/>\n";
  x += "    <geom name=\"floor\" type=\"plane\" pos=\"0 0 -0.7\" size=\"2 2 0.1\" rgba=\"0.25 0.25 "
       "0.28 1\"/>\n";
  // Drawn as a box, colliding as a plane at its top (see scene.cc: box-box contacts now and then
  // launch a resting block).
  x += "    <geom name=\"table\" type=\"box\" pos=\"0 0 -0.02\" size=\"" +
       f("%.3f %.3f 0.02", g::kTableHalfX, g::kTableHalfY) +
       "\" contype=\"0\" conaffinity=\"0\" rgba=\"0.55 0.45 0.35 1\"/>\n";
  x += "    <geom name=\"table_top\" type=\"plane\" pos=\"0 0 0\" size=\"" +
       f("%.3f %.3f 0.01", g::kTableHalfX, g::kTableHalfY) + "\" group=\"3\" rgba=\"0 0 0 0\"/>\n";
  // Framed on the items' regions (|x| < 0.3 m): a cube is about 4 px wide at 64 px.
  const double high[3] = {0, -0.20, 0.80}, high_at[3] = {0, 0.0, 0.0};
  const double low[3] = {0, -0.62, 0.24}, low_at[3] = {0, 0.0, 0.08};
  x += world_camera("cam_high", high, high_at, 44);
  x += world_camera("cam_low", low, low_at, 56);
  x += arm(kLeftArm);
  x += arm(kRightArm);
  for (size_t i = 0; i < task.items.size(); ++i) x += item_body(static_cast<int>(i), task.items[i]);
  x += "  </worldbody>\n  <contact>\n";
  for (const char* p : {"left", "right"})
    x += std::string("    <exclude body1=\"") + p + "_finger_a\" body2=\"" + p + "_finger_b\"/>\n";
  x += "  </contact>\n  <equality>\n";
  for (const char* p : {"left", "right"})
    x += std::string("    <joint joint1=\"") + p + "_finger_b\" joint2=\"" + p +
         "_finger_a\" polycoef=\"0 1 0 0 0\" solref=\"0.005 1\"/>\n";
  x += "  </equality>\n  <actuator>\n";
  for (const char* p : {"left", "right"}) {
    for (const char* j :
         {"waist", "shoulder", "elbow", "forearm_roll", "wrist_pitch", "wrist_roll"})
      x += std::string("    <position name=\"") + p + "_" + j + "\" joint=\"" + p + "_" + j +
           "\" ctrlrange=\"-6.3 6.3\"/>\n";
    // The gripper: one actuator on the first finger (the second follows), force-limited so a
    // closed gripper squeezes instead of crushing through the object.
    x += std::string("    <position name=\"") + p + "_gripper\" joint=\"" + p +
         "_finger_a\" kp=\"300\" ctrlrange=\"" + f("0 %.3f", kBimanualFingerTravel) +
         "\" forcerange=\"-15 15\"/>\n";
  }
  x += "  </actuator>\n</mujoco>\n";
  return x;
}

}  // namespace smodp::sim
