#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "smodp/dds/node.h"

namespace smodp::dds {
namespace {

using nlohmann::json;

template <typename T>
void get(const json& j, const char* key, T* out) {
  auto it = j.find(key);
  if (it == j.end()) return;
  try {
    *out = it->get<T>();
  } catch (const json::exception& e) {
    throw std::runtime_error(std::string("node config: key '") + key + "': " + e.what());
  }
}

}  // namespace

const char* to_string(NodeState s) {
  switch (s) {
    case NodeState::kIdle:
      return "IDLE";
    case NodeState::kWaiting:
      return "WAITING";
    case NodeState::kRunning:
      return "RUNNING";
    case NodeState::kHold:
      return "HOLD";
    case NodeState::kError:
      return "ERROR";
  }
  return "?";
}

NodeConfig default_node_config() {
  NodeConfig c;
  c.cameras = {{"agentview", "rt/robot/agentview/image_raw", sdk::CropMode::kCenter, false},
               {"eye_in_hand", "rt/robot/eye_in_hand/image_raw", sdk::CropMode::kCenter, false}};
  return c;
}

NodeConfig load_node_config(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw std::runtime_error("node config: cannot read " + path);
  json j;
  try {
    j = json::parse(f);
  } catch (const json::exception& e) {
    throw std::runtime_error("node config " + path + ": " + e.what());
  }
  if (!j.is_object()) throw std::runtime_error("node config " + path + ": not a JSON object");
  static const char* kKeys[] = {"domain",
                                "cameras",
                                "joint_states_topic",
                                "joint_names",
                                "task_topic",
                                "instruction_topic",
                                "trajectory_topic",
                                "chunk_topic",
                                "heartbeat_topic",
                                "diagnostics_topic",
                                "action_names",
                                "frame_id",
                                "dt",
                                "sync_tolerance",
                                "max_age",
                                "max_rate_hz",
                                "deadline_ms",
                                "heartbeat_hz",
                                "diagnostics_hz",
                                "sensor_depth",
                                "chunk_depth",
                                "seed",
                                "default_task",
                                "unknown_task",
                                "kernel",
                                "verbose",
                                "action_min",
                                "action_max",
                                "action_max_step",
                                "added_delay_ms",
                                "trajectory_velocities",
                                "trajectory_upsample",
                                "comment"};
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool known = false;
    for (const char* k : kKeys) known = known || it.key() == k;
    if (!known)
      throw std::runtime_error("node config " + path + ": unknown key '" + it.key() + "'");
  }
  NodeConfig c = default_node_config();
  get(j, "domain", &c.domain);
  if (j.contains("cameras")) {
    c.cameras.clear();
    for (const auto& cj : j["cameras"]) {
      CameraConfig cam;
      get(cj, "name", &cam.name);
      get(cj, "topic", &cam.topic);
      std::string crop = "center";
      get(cj, "crop", &crop);
      if (!sdk::parse_crop_mode(crop, &cam.crop))
        throw std::runtime_error("node config: camera '" + cam.name +
                                 "': crop must be center or "
                                 "stretch, not '" +
                                 crop + "'");
      get(cj, "flip_vertical", &cam.flip_vertical);
      if (cam.name.empty() || cam.topic.empty())
        throw std::runtime_error("node config: every camera needs a name and a topic");
      c.cameras.push_back(cam);
    }
  }
  get(j, "joint_states_topic", &c.joint_states_topic);
  get(j, "joint_names", &c.joint_names);
  get(j, "task_topic", &c.task_topic);
  get(j, "instruction_topic", &c.instruction_topic);
  get(j, "trajectory_topic", &c.trajectory_topic);
  get(j, "chunk_topic", &c.chunk_topic);
  get(j, "heartbeat_topic", &c.heartbeat_topic);
  get(j, "diagnostics_topic", &c.diagnostics_topic);
  get(j, "action_names", &c.action_names);
  get(j, "frame_id", &c.frame_id);
  get(j, "dt", &c.dt);
  get(j, "sync_tolerance", &c.sync_tolerance);
  get(j, "max_age", &c.max_age);
  get(j, "max_rate_hz", &c.max_rate_hz);
  get(j, "deadline_ms", &c.deadline_ms);
  get(j, "heartbeat_hz", &c.heartbeat_hz);
  get(j, "diagnostics_hz", &c.diagnostics_hz);
  get(j, "sensor_depth", &c.sensor_depth);
  get(j, "chunk_depth", &c.chunk_depth);
  get(j, "seed", &c.seed);
  get(j, "default_task", &c.default_task);
  std::string unknown = "reject";
  get(j, "unknown_task", &unknown);
  if (unknown == "reject")
    c.unknown_task = UnknownTask::kReject;
  else if (unknown == "embed")
    c.unknown_task = UnknownTask::kEmbed;
  else
    throw std::runtime_error("node config: unknown_task must be reject or embed");
  get(j, "kernel", &c.kernel);
  get(j, "verbose", &c.verbose);
  get(j, "action_min", &c.action_min);
  get(j, "action_max", &c.action_max);
  get(j, "action_max_step", &c.action_max_step);
  get(j, "added_delay_ms", &c.added_delay_ms);
  get(j, "trajectory_velocities", &c.trajectory_velocities);
  get(j, "trajectory_upsample", &c.trajectory_upsample);
  if (c.trajectory_upsample < 1 || c.trajectory_upsample > 100)
    throw std::runtime_error("node config: trajectory_upsample must be 1..100");
  if (!(c.added_delay_ms >= 0))
    throw std::runtime_error("node config: added_delay_ms must be >= 0");
  auto positive = [](double v, const char* k) {
    if (!(v > 0)) throw std::runtime_error(std::string("node config: ") + k + " must be > 0");
  };
  positive(c.dt, "dt");
  positive(c.max_age, "max_age");
  positive(c.heartbeat_hz, "heartbeat_hz");
  positive(c.diagnostics_hz, "diagnostics_hz");
  if (c.sync_tolerance < 0 || c.max_rate_hz < 0 || c.deadline_ms < 0)
    throw std::runtime_error("node config: sync_tolerance, max_rate_hz, deadline_ms must be >= 0");
  if (c.sensor_depth < 1 || c.chunk_depth < 1)
    throw std::runtime_error("node config: sensor_depth and chunk_depth must be >= 1");
  return c;
}

}  // namespace smodp::dds
