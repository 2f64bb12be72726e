// PolicyNode's internals, shared by node.cc (inputs, state, threads) and node_publish.cc
// (outgoing messages).
#pragma once

#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "smodp/dds/checks.h"
#include "smodp/dds/node.h"
#include "smodp/dds/participant.h"
#include "smodp/sdk/action_limits.h"
#include "smodp/sdk/policy_runner.h"

namespace smodp::dds {

struct CameraSlot {
  CameraConfig cfg;
  std::unique_ptr<sdk::Preprocessor> pre;
  dds_entity_t reader = 0;
  // frames[f], oldest first, each image_size^2 * 3 RGB; the first frame fills them all.
  std::vector<std::vector<uint8_t>> frames;
  std::vector<uint8_t> scratch;
  int64_t stamp_ns = 0;    // newest frame's header stamp; 0: none yet
  int64_t receive_ns = 0;  // when it arrived
  double preprocess_ms = 0;
  bool refill = false;  // the next frame fills the whole history
  std::string last_error;  // why the newest rejected frame was rejected (bounded)
  int64_t reject_ns = 0;   // when it arrived; 0: none rejected
};

struct JointSample {
  int64_t stamp_ns = 0;
  int64_t receive_ns = 0;
  std::vector<float> values;  // proprio_dim
};

// What the policy should pursue; `embedding` is used when index < 0.
struct TaskSlot {
  bool set = false;
  std::string text;
  std::string shown;  // `text` as published: bounded_text(text)
  uint32_t id = 0;
  int index = -1;
  std::vector<float> embedding;
  uint64_t base_seed = 0;
  uint64_t chunks = 0;  // chunks sampled for this task: the next seed is base_seed + chunks
};

// One synchronised observation handed to the policy thread.
struct Request {
  bool pending = false;
  int64_t stamp_ns = 0;  // the observation's stamp (the first camera's frame)
  int64_t receive_ns = 0;
  double preprocess_ms = 0;
  int joint = -1;  // index into the joint ring
};

struct PolicyNode::Impl {
  Impl(const std::string& model_path, const NodeConfig& cfg);
  ~Impl();

  // node.cc
  void receive_loop();
  void policy_loop();
  void on_image(CameraSlot& cam, const sensor_msgs_msg_dds__Image_& msg);
  void on_joint_state(const sensor_msgs_msg_dds__JointState_& msg);
  void on_task(const std::string& text, uint32_t id, bool seeded, uint64_t seed);
  void try_trigger(int64_t now);
  void wait_until(int64_t t);  // with mu held: look again at time t (ns) at the latest
  void update_state(int64_t now);
  std::string joint_problem(int64_t now, int64_t max_age) const;  // "" when fresh
  void set_state(NodeState s, const std::string& reason);

  // node_limits.cc
  void init_limits();
  // Limits r's actions in place of the runtime's (r->actions then points to `limited`);
  // false when the chunk has a NaN/Inf and must not be published.
  bool limit_chunk(runtime::ActResult* r, int64_t stamp_ns);
  void emulate_delay() const;

  // node_trajectory.cc: JointTrajectory points (positions, velocities, upsampling).
  void init_trajectory_points();
  void fill_trajectory_points(const runtime::ActResult& r);

  // node_publish.cc
  void init_messages();
  void publish_chunk(const runtime::ActResult& r, const Request& req, const TaskSlot& task,
                     uint64_t seed, double inference_ms, int64_t publish_ns);
  void publish_stop();
  void publish_heartbeat();
  void publish_diagnostics();

  NodeConfig cfg;
  std::string model_path;
  std::unique_ptr<sdk::PolicyRunner> runner;
  models::ModelConfig mc;
  Participant participant;
  std::vector<CameraSlot> cams;
  dds_entity_t joint_reader = 0, task_reader = 0, instruction_reader = 0;
  dds_entity_t trajectory_writer = 0, chunk_writer = 0, heartbeat_writer = 0, diag_writer = 0;
  dds_entity_t guard = 0, waitset = 0;

  // Everything below `mu` is shared between the two threads.
  std::mutex mu;
  std::condition_variable cv;
  bool stopping = false;
  std::vector<JointSample> joints;  // ring
  std::vector<float> joint_tmp, request_proprio;
  std::vector<uint8_t> request_images;  // the pending observation's frames
  int64_t wake_at = 0;
  int joint_next = 0, joint_count = 0;
  TaskSlot task;
  Request request;
  int64_t last_used_stamp = 0;
  int64_t last_chunk_ns = 0;
  int64_t running_since_ns = 0;
  std::string sync_problem;
  NodeState st = NodeState::kIdle;
  std::string reason = "no task";
  std::string last_rejection;  // bounded
  std::string joint_error;     // why the newest rejected joint state was rejected
  int64_t joint_reject_ns = 0;
  int64_t joint_receive_ns = 0;  // when the newest valid joint state arrived
  std::vector<double> latencies_ms;  // ring of the last chunks' observation-to-publish times
  size_t latency_next = 0;
  double last_preprocess_ms = 0, last_inference_ms = 0, last_latency_ms = 0;

  NodeStats stats;
  std::thread receiver, worker;
  bool started = false;
  bool state_dirty = false;  // the state or the task changed: publish soon (not on rejections)
  LogLimiter log_limit;      // -v lines, at most one per second per reason
  uint64_t heartbeat_seq = 0;

  // Preallocated policy inputs and outgoing message storage (node_publish.cc).
  std::vector<uint8_t> in_images;
  std::vector<const uint8_t*> in_ptrs;
  std::vector<float> in_proprio, in_goal;
  // Outgoing chunk and trajectory messages, pointing into storage sized once at start.
  struct Messages {
    std::vector<std::string> names;
    std::vector<char*> name_ptrs;
    std::vector<double> positions, velocities;  // points x action_dim
    std::vector<double> times;                  // points
    std::vector<trajectory_msgs_msg_dds__JointTrajectoryPoint_> points;
    trajectory_msgs_msg_dds__JointTrajectory_ traj{};
    trajectory_msgs_msg_dds__JointTrajectory_ stop{};
    smodp_msgs_msg_dds__ActionChunk_ chunk{};
    std::vector<float> actions, gates;
    std::vector<int32_t> experts;
    std::string skill;
    uint64_t seq = 0;
  };
  std::unique_ptr<Messages> msgs;

  // Safety limits (policy thread only): the last published chunk, to rate-limit the next
  // one's first action against the action the robot is executing at its stamp.
  std::unique_ptr<sdk::ActionLimits> limits;
  std::vector<float> limited, prev_limited;
  int64_t prev_limited_stamp = 0;
};

}  // namespace smodp::dds
