// The policy node behind `smodp node`: subscribes to a robot's cameras, joint states and task
// topic, assembles the latest synchronised observation, runs the policy on its own thread and
// publishes the action chunk (trajectory_msgs/JointTrajectory and smodp_msgs/ActionChunk), a
// heartbeat and diagnostics. Bad input never stops it: malformed samples are counted and
// dropped, stale or missing input puts it in HOLD with the reason in the diagnostics.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "smodp/sdk/preprocess.h"

namespace smodp::dds {

struct CameraConfig {
  std::string name;   // e.g. "agentview"; the model's views are the cameras in this order
  std::string topic;  // sensor_msgs/Image, best effort
  sdk::CropMode crop = sdk::CropMode::kCenter;
  bool flip_vertical = false;
};

enum class UnknownTask { kReject, kEmbed };

// Every key of node.json (sdk/config/node.json lists the defaults; docs/dds.md explains them).
struct NodeConfig {
  int domain = 0;
  std::vector<CameraConfig> cameras;
  std::string joint_states_topic = "rt/robot/joint_states";
  // Joint names picked, in this order, as the proprio vector; empty: JointState.position
  // must have exactly proprio_dim entries and is used as is.
  std::vector<std::string> joint_names;
  std::string task_topic = "rt/smodp/task";                // smodp_msgs/Task, latched
  std::string instruction_topic = "rt/smodp/instruction";  // std_msgs/String
  std::string trajectory_topic = "rt/smodp/joint_trajectory";
  std::string chunk_topic = "rt/smodp/action_chunk";
  std::string heartbeat_topic = "rt/smodp/heartbeat";
  std::string diagnostics_topic = "rt/diagnostics";
  std::vector<std::string> action_names;  // JointTrajectory.joint_names; empty: a0, a1, ...
  std::string frame_id = "smodp";
  double dt = 0.05;               // seconds between consecutive actions of a chunk
  double sync_tolerance = 0.025;  // max |image stamp - joint state stamp|, seconds
  double max_age = 0.5;           // older observations are stale, seconds
  double max_rate_hz = 0;         // cap on chunks per second; 0: as fast as observations come
  double deadline_ms = 0;         // observation-to-chunk budget; 0: n_exec * dt
  double heartbeat_hz = 2;
  double diagnostics_hz = 1;
  int sensor_depth = 2;      // KEEP_LAST depth of the camera and joint-state readers
  int chunk_depth = 10;      // KEEP_LAST depth of the reliable chunk writers
  uint64_t seed = 0;         // chunk seeds of tasks given without a seed: seed + chunk index
  std::string default_task;  // task before any task message; "" waits for one
  UnknownTask unknown_task = UnknownTask::kReject;
  std::string kernel = "auto";
  bool verbose = false;
  // Safety limits on every published action (action_dim values each; empty: none). A chunk
  // with a NaN or Inf is never published: the node sends the stop trajectory instead.
  std::vector<float> action_min, action_max, action_max_step;
  // Sleep this long after each inference before publishing: emulates a slower computer (a
  // larger model on a small board) when measuring how a robot copes with latency.
  double added_delay_ms = 0;
  // JointTrajectory points carry velocities (a controller then interpolates cubically), and
  // `trajectory_upsample` points per action interval (1: one point per action).
  bool trajectory_velocities = true;
  int trajectory_upsample = 1;
};

// Reads a node.json over the defaults; throws std::runtime_error naming the bad key.
NodeConfig load_node_config(const std::string& path);
NodeConfig default_node_config();  // two cameras: agentview, eye_in_hand (the simulator's)

enum class NodeState : uint8_t { kIdle = 0, kWaiting = 1, kRunning = 2, kHold = 3, kError = 4 };
const char* to_string(NodeState s);

// Counters, readable from any thread while the node runs.
struct NodeStats {
  std::atomic<uint64_t> chunks{0};
  std::atomic<uint64_t> deadline_misses{0};
  std::atomic<uint64_t> dropped_observations{0};  // superseded before the policy was free
  std::atomic<uint64_t> lost_samples{0};          // reported lost by DDS
  std::atomic<uint64_t> malformed_images{0};
  std::atomic<uint64_t> malformed_joint_states{0};
  std::atomic<uint64_t> unknown_tasks{0};
  std::atomic<uint64_t> policy_errors{0};
  std::atomic<uint64_t> holds{0};             // transitions into HOLD
  std::atomic<uint64_t> clipped_actions{0};   // published actions changed by the limits
  std::atomic<uint64_t> nonfinite_chunks{0};  // chunks with a NaN/Inf, not published
};

class PolicyNode {
 public:
  // Loads the model and creates every reader and writer; throws std::runtime_error with a
  // clear message (bad model, camera count not the model's view count, DDS failure).
  PolicyNode(const std::string& model_path, const NodeConfig& cfg);
  ~PolicyNode();
  PolicyNode(const PolicyNode&) = delete;
  PolicyNode& operator=(const PolicyNode&) = delete;

  void start();  // the receive and policy threads
  void stop();   // idempotent; joins the threads (safe to call from any thread but theirs)

  NodeState state() const;
  const NodeStats& stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace smodp::dds
