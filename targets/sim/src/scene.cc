// The MJCF of a task's scene, written here: a table, the gripper (a mocap-welded hand with two
// position-controlled fingers), the task's objects (free bodies) and receptacles (fixed).
#include <string>

#include "mjcf.h"
#include "smodp/sim/env.h"

namespace smodp::sim {
namespace {

using mjcf::f;
using mjcf::rgba;

std::string object_body(int i, const ObjectSpec& o) {
  std::string geom;
  if (o.shape == Shape::kCan)
    geom = "type=\"cylinder\" size=\"" + f("%.4f %.4f", o.half[0], o.half[2]) + "\"";
  else
    geom = "type=\"box\" size=\"" + f("%.4f %.4f %.4f", o.half[0], o.half[1], o.half[2]) + "\"";
  return "    <body name=\"obj" + std::to_string(i) + "\" pos=\"0 0 " + f("%.4f", o.half[2]) +
         "\">\n      <freejoint name=\"obj" + std::to_string(i) +
         "_free\"/>\n"
         "      <geom name=\"obj" +
         std::to_string(i) + "\" " + geom + " mass=\"0.05\" rgba=\"" + rgba(o.rgba) +
         "\" friction=\"1.5 0.02 0.002\"/>\n    </body>\n";
}

std::string receptacle_body(int i, const ReceptacleSpec& r) {
  const std::string n = "rec" + std::to_string(i);
  std::string s = "    <body name=\"" + n + "\" pos=\"0 0 0\">\n";
  const std::string col = rgba(r.rgba);
  switch (r.kind) {
    case ReceptacleKind::kPlate:
      s += "      <geom name=\"" + n + "\" type=\"cylinder\" size=\"" + f("%.4f 0.004", r.half[0]) +
           "\" pos=\"0 0 0.004\" rgba=\"" + col + "\"/>\n";
      break;
    case ReceptacleKind::kPad:
      s += "      <geom name=\"" + n + "\" type=\"box\" size=\"" +
           f("%.4f %.4f 0.002", r.half[0], r.half[1]) + "\" pos=\"0 0 0.002\" rgba=\"" + col +
           "\"/>\n";
      break;
    case ReceptacleKind::kTray:
    case ReceptacleKind::kBasket: {
      const double t = 0.005, hx = r.half[0], hy = r.half[1], hw = r.wall / 2;
      s += "      <geom name=\"" + n + "\" type=\"box\" size=\"" +
           f("%.4f %.4f 0.004", hx + t, hy + t) + "\" pos=\"0 0 0.004\" rgba=\"" + col + "\"/>\n";
      const double z = 0.008 + hw;
      s += "      <geom type=\"box\" size=\"" + f("%.4f %.4f %.4f", t, hy + t, hw) + "\" pos=\"" +
           f("%.4f 0 %.4f", hx + t, z) + "\" rgba=\"" + col + "\"/>\n";
      s += "      <geom type=\"box\" size=\"" + f("%.4f %.4f %.4f", t, hy + t, hw) + "\" pos=\"" +
           f("%.4f 0 %.4f", -hx - t, z) + "\" rgba=\"" + col + "\"/>\n";
      s += "      <geom type=\"box\" size=\"" + f("%.4f %.4f %.4f", hx + t, t, hw) + "\" pos=\"" +
           f("0 %.4f %.4f", hy + t, z) + "\" rgba=\"" + col + "\"/>\n";
      s += "      <geom type=\"box\" size=\"" + f("%.4f %.4f %.4f", hx + t, t, hw) + "\" pos=\"" +
           f("0 %.4f %.4f", -hy - t, z) + "\" rgba=\"" + col + "\"/>\n";
      break;
    }
  }
  return s + "    </body>\n";
}

}  // namespace

std::string scene_xml(const Task& task, int image_size) {
  std::string x;
  x += "<mujoco model=\"smodp_" + task.name + "\">\n  <compiler autolimits=\"true\"/>\n";
  // Elliptic cones with a high impratio and a few no-slip iterations keep grasped objects from
  // creeping out of the fingers.
  x += "  <option timestep=\"0.002\" cone=\"elliptic\" impratio=\"10\" noslip_iterations=\"3\"/>\n";
  x += mjcf::visual(image_size);
  x += "  <default>\n    <geom condim=\"4\" solref=\"0.005 1\" friction=\"1 0.01 0.001\"/>\n  "
       "</default>\n";
  x += "  <worldbody>\n";
  x += "    <light pos=\"0 -0.3 1.2\" dir=\"0 0.25 -1\" castshadow=\"false\" diffuse=\"0.5 0.5 "
       "0.5\"/>\n";
  x += "    <geom name=\"floor\" type=\"plane\" pos=\"0 0 -0.6\" size=\"2 2 0.1\" rgba=\"0.25 0.25 "
       "0.28 1\"/>\n";
  // The table is drawn as a box but collides as a plane at its top: MuJoCo's box-box test
  // now and then reports a resting block half a metre deep in the table and launches it
  // off the table; plane contacts do not. Group 3 is not drawn.
  x += "    <geom name=\"table\" type=\"box\" pos=\"0 0 -0.02\" size=\"0.34 0.28 0.02\" "
       "contype=\"0\" conaffinity=\"0\" rgba=\"0.72 0.6 0.45 1\"/>\n";
  x += "    <geom name=\"table_top\" type=\"plane\" pos=\"0 0 0\" size=\"0.34 0.28 0.01\" "
       "group=\"3\" rgba=\"0 0 0 0\"/>\n";
  x += "    <camera name=\"agentview\" pos=\"0 -0.456 0.549\" xyaxes=\"1 0 0 0 0.762 0.648\" "
       "fovy=\"45\"/>\n";
  x += "    <body name=\"hand_target\" mocap=\"true\" pos=\"0 -0.05 0.2\"/>\n";
  x +=
      "    <body name=\"hand\" pos=\"0 -0.05 0.2\">\n"
      "      <freejoint name=\"hand_free\"/>\n"
      "      <inertial pos=\"0 0 0\" mass=\"0.4\" diaginertia=\"0.002 0.002 0.002\"/>\n"
      "      <geom name=\"palm\" type=\"box\" size=\"0.055 0.016 0.01\" rgba=\"0.2 0.2 0.22 1\"/>\n"
      "      <camera name=\"eye_in_hand\" pos=\"0 0.045 -0.005\" xyaxes=\"1 0 0 0 0.94 0.34\" "
      "fovy=\"75\"/>\n"
      "      <body name=\"finger_l\" pos=\"0 0 -0.035\">\n"
      "        <joint name=\"finger_l\" type=\"slide\" axis=\"-1 0 0\" range=\"0 0.045\" "
      "damping=\"2\"/>\n"
      "        <geom name=\"finger_l\" type=\"box\" size=\"0.005 0.012 0.03\" pos=\"-0.005 0 0\" "
      "mass=\"0.02\" "
      "friction=\"2 0.02 0.002\" rgba=\"0.35 0.35 0.38 1\"/>\n"
      "      </body>\n"
      "      <body name=\"finger_r\" pos=\"0 0 -0.035\">\n"
      "        <joint name=\"finger_r\" type=\"slide\" axis=\"1 0 0\" range=\"0 0.045\" "
      "damping=\"2\"/>\n"
      "        <geom name=\"finger_r\" type=\"box\" size=\"0.005 0.012 0.03\" pos=\"0.005 0 0\" "
      "mass=\"0.02\" "
      "friction=\"2 0.02 0.002\" rgba=\"0.35 0.35 0.38 1\"/>\n"
      "      </body>\n"
      "    </body>\n";
  for (size_t i = 0; i < task.receptacles.size(); ++i)
    x += receptacle_body(static_cast<int>(i), task.receptacles[i]);
  for (size_t i = 0; i < task.objects.size(); ++i)
    x += object_body(static_cast<int>(i), task.objects[i]);
  x += "  </worldbody>\n";
  x += "  <equality>\n    <weld body1=\"hand\" body2=\"hand_target\" solref=\"0.01 1\"/>\n  "
       "</equality>\n";
  x += "  <contact>\n    <exclude body1=\"hand\" body2=\"finger_l\"/>\n"
       "    <exclude body1=\"hand\" body2=\"finger_r\"/>\n  </contact>\n";
  x += "  <actuator>\n"
       "    <position name=\"finger_l\" joint=\"finger_l\" kp=\"300\" ctrlrange=\"0 0.045\" "
       "forcerange=\"-12 12\"/>\n"
       "    <position name=\"finger_r\" joint=\"finger_r\" kp=\"300\" ctrlrange=\"0 0.045\" "
       "forcerange=\"-12 12\"/>\n"
       "  </actuator>\n";
  x += "</mujoco>\n";
  return x;
}

}  // namespace smodp::sim
