// Shared pieces of the DDS tests: loopback configuration, a tiny model, a `smodp node`
// child process, and a fake robot (writers of camera/joint/task topics, readers of the
// node's outputs).
#pragma once

#include <sys/types.h>

#include <csignal>
#include <cstdint>
#include <string>
#include <vector>

#include "smodp/dds/participant.h"

namespace smodp::test {

// CYCLONEDDS_URI -> the repository's loopback cyclonedds.xml (multicast off).
void use_loopback_config();

std::string temp_dir(const std::string& name);
void run_cli(const std::string& args);  // `smodp <args>`, asserting exit code 0

struct TaskEntry {
  std::string name, instruction;
};
// A randomly initialised model (built-in config name or JSON file; `tiny` by default) with this
// task table, built with smodp init + convert.
std::string make_tiny_model(const std::string& dir, const std::vector<TaskEntry>& tasks,
                            const std::string& config = "tiny");

// A node.json with fast heartbeat/diagnostics and `extra` JSON members appended.
std::string write_node_config(const std::string& dir, const std::string& extra = "");

class NodeProcess {
 public:
  NodeProcess(const std::string& model, const std::string& config, int domain,
              const std::string& log);
  ~NodeProcess();
  bool running();
  int stop(int sig = 15);  // the exit status (or 128 + signal)
  pid_t pid() const { return pid_; }
  // VmRSS of the node process in bytes (0 if it cannot be read).
  uint64_t resident_bytes() const;
  std::string log() const;

 private:
  pid_t pid_ = -1;
  std::string log_;
};

// The single arm's two cameras, as sdk/config/node.json names them.
std::vector<std::string> default_camera_topics();

class FakeRobot {
 public:
  explicit FakeRobot(int domain,
                     const std::vector<std::string>& camera_topics = default_camera_topics());
  // The node's chunk, heartbeat and trajectory writers have matched our readers, and our
  // joint-state writer its reader.
  bool wait_node(double seconds);

  void send_task(const std::string& task, uint32_t id, bool seeded, uint64_t seed);
  void send_image(int camera, int64_t stamp, int w, int h, const char* enc, int step,
                  const std::vector<uint8_t>& data);
  void send_joints(int64_t stamp, const std::vector<double>& pos);
  void send_instruction(const std::string& text);  // std_msgs/String on rt/smodp/instruction
  // Every camera (RGB, w x h) and joint states with one stamp.
  void send_observation(int64_t stamp, const std::vector<uint8_t>& rgb, int size,
                        const std::vector<double>& pos);

  struct Chunk {
    uint64_t seq = 0, seed = 0;
    int64_t obs_stamp = 0;
    uint32_t task_id = 0, horizon = 0, action_dim = 0, n_exec = 0;
    float dt = 0;
    std::vector<float> actions;
    std::vector<int32_t> experts;
    std::string task, skill;
  };
  // Waits for a chunk of observation `stamp` (any stamp if 0); false on timeout.
  bool wait_chunk(int64_t stamp, double seconds, Chunk* out);
  int chunks_seen() const { return chunks_seen_; }

  struct Trajectory {
    std::vector<std::string> names;
    std::vector<std::vector<double>> points, velocities;
    std::vector<double> times;
    int64_t stamp = 0;
  };
  bool wait_trajectory(double seconds, Trajectory* out, bool want_empty);

  struct Heartbeat {
    int state = -1;
    std::string state_name, reason;
    uint32_t task_id = 0;
    uint64_t clipped_actions = 0;
  };
  // Waits for a heartbeat whose state name is `state` (and whose reason contains `reason`).
  bool wait_heartbeat(const std::string& state, const std::string& reason, double seconds,
                      Heartbeat* out = nullptr);
  // Waits for a heartbeat that reports task `id` (the node has taken the task).
  bool wait_task(uint32_t id, double seconds);
  // Newest diagnostics key/values within `seconds`, waiting for `key` to satisfy `pred`.
  bool wait_diagnostic(const std::string& key, bool (*pred)(const std::string&), double seconds,
                       std::string* value = nullptr);

  // What the node published on its heartbeat and diagnostics topics over a time, taken as it
  // arrives (the readers keep 50 samples; a burst would otherwise hide in their history).
  struct Published {
    // The node's stamp of each sample received: a rate judged by them does not depend on
    // delivery delays.
    std::vector<int64_t> heartbeat_stamps_ns, diagnostics_stamps_ns;
    size_t longest_text = 0;  // the longest text field of any heartbeat or diagnostics
    std::string last_rejection, malformed_images, malformed_joint_states, unknown_tasks;
    int heartbeats() const { return static_cast<int>(heartbeat_stamps_ns.size()); }
    int diagnostics() const { return static_cast<int>(diagnostics_stamps_ns.size()); }
  };
  Published count_published(double seconds);
  void drain_status();  // drops every heartbeat and diagnostics received so far

 private:
  dds::Participant p_;
  std::vector<dds_entity_t> cam_;
  dds_entity_t joints_, task_, instruction_, chunk_, traj_, hb_, diag_;
  int chunks_seen_ = 0;
};

std::vector<uint8_t> test_image(int size, int seed);
std::vector<double> test_joints(int seed, int n = 9);

}  // namespace smodp::test
