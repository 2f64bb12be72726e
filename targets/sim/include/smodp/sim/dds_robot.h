// The simulated robot over DDS: publishes its cameras (sensor_msgs/Image) and joint states
// (sensor_msgs/JointState) on the topics a real robot would, sends the task, and executes the
// action chunks a policy node publishes (receding horizon). `smodp sim serve` runs it for one
// suite; `smodp eval --via-dds` drives closed-loop episodes through whichever node serves the
// domain, with the same chunk seeds as the in-process `smodp eval`.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "smodp/sdk/action_scheduler.h"
#include "smodp/sim/env.h"
#include "smodp/sim/eval.h"
#include "smodp/sim/tasks.h"

namespace smodp::sim {

class BimanualEnv;
struct BimanualSuite;

// A real-time controller instead of lockstep: the robot steps at rate_hz whether or not a
// chunk has arrived, and sdk::ActionScheduler decides when to ask for the next chunk and which
// action each tick executes; sdk::ActionLimits bounds every action to [-1, 1] after it.
struct RealtimeOptions {
  double rate_hz = 0;  // 0: lockstep (run_episode waits for every chunk)
  sdk::MergePolicy merge = sdk::MergePolicy::kReplace;
  double ensemble_k = 0.01;
  int blend_steps = 3;
  // Ask for the next chunk when this many actions remain; < 0: horizon - n_exec, so a chunk
  // is requested after n_exec actions, as often as lockstep replans.
  int threshold_actions = -1;
  bool latency_aware = true;
  int horizon = 0, n_exec = 0;  // the model's (required)
};

struct DdsRobotOptions {
  int domain = 0;
  // "single" publishes agentview_topic and eye_in_hand_topic and 9 joint states; "bimanual"
  // publishes rt/robot/<camera>/image_raw for cam_high, cam_low, cam_left_wrist and
  // cam_right_wrist and the 14 joints of sdk/config/node_bimanual.json (lockstep only).
  std::string robot = "single";
  std::string agentview_topic = "rt/robot/agentview/image_raw";
  std::string eye_in_hand_topic = "rt/robot/eye_in_hand/image_raw";
  std::string joint_states_topic = "rt/robot/joint_states";
  std::string task_topic = "rt/smodp/task";
  std::string chunk_topic = "rt/smodp/action_chunk";
  std::string heartbeat_topic = "rt/smodp/heartbeat";
  std::string encoding = "rgb8";  // rgb8 or bgr8: what the cameras claim to deliver
  int n_exec = 0;                 // actions executed per chunk; 0: the chunk's n_exec
  double chunk_timeout = 1.0;     // s without the chunk of an observation: publish it afresh
  double give_up = 30.0;          // s without any chunk: the episode fails with an error
  double node_timeout = 30.0;     // s to wait for a node to appear
  bool verbose = false;
  RealtimeOptions realtime;
};

// One episode through the node. `action_digest` hashes the bits of every executed action,
// so two runs that executed the same chunks give the same value.
struct DdsEpisode {
  bool success = false;
  int steps = 0;
  int chunks = 0;
  int republished = 0;      // observations sent again after chunk_timeout
  int seed_mismatches = 0;  // chunks whose seed was not the in-process eval's
  uint64_t action_digest = 0;
  // Smoothness: mean over steps of |jerk|^2 of the commanded hand position (m^2/s^6), from the
  // position deltas each executed action commands.
  double mean_sq_jerk = 0;
  // Real-time only: control ticks with no planned action (the hand held still), chunks
  // dropped because every action was stale, stale leading actions skipped, actions bounded.
  // late_ticks: the controller fell more than a period behind and skipped ticks (an
  // overloaded machine; the simulation does not advance for them).
  int no_action_steps = 0, stale_chunks = 0, stale_actions = 0, clipped_actions = 0;
  int late_ticks = 0;
  double hand[3] = {0, 0, 0};
  std::vector<double> round_trip_ms;  // observation published -> chunk received
  std::vector<double> inference_ms;   // as the node reports it
  std::vector<double> preprocess_ms;
};

class DdsRobot {
 public:
  explicit DdsRobot(const DdsRobotOptions& opts);  // throws std::runtime_error
  ~DdsRobot();
  DdsRobot(const DdsRobot&) = delete;
  DdsRobot& operator=(const DdsRobot&) = delete;

  // Waits until a node's chunk writer has matched this robot's reader; false on timeout.
  bool wait_for_node(double seconds);
  // One episode of suite.tasks[t] from fixed initial state e, rendered by `env` (its task
  // must be that task). Chunk k is expected with the seed the in-process eval uses:
  // hash_seed("eval", seed, t << 32 | e) + k. Throws std::runtime_error if the node is gone
  // for longer than give_up.
  // With options.realtime.rate_hz > 0 the episode runs in real time (run_realtime_episode).
  DdsEpisode run_episode(SimEnv& env, const Suite& suite, int t, int e, uint64_t seed);
  DdsEpisode run_realtime_episode(SimEnv& env, const Suite& suite, int t, int e, uint64_t seed);
  // The same for the bimanual robot (options.robot "bimanual"), lockstep. Chunk k is expected
  // with the seed `smodp eval --robot bimanual` uses: bimanual_eval_chunk_seed(seed, t, e) + k.
  DdsEpisode run_bimanual_episode(BimanualEnv& env, const BimanualSuite& suite, int t, int e,
                                  uint64_t seed);

  // Streams like a real robot for `seconds`: an observation every 1/rate_hz s, each step
  // executing the next action of the newest chunk (the episode restarts when it ends).
  // Counts the observations that never got a chunk.
  struct StreamStats {
    int64_t observations = 0, chunks = 0, missing = 0, episodes = 0;
    std::vector<double> round_trip_ms;  // observation stamp -> chunk received here
    std::vector<double> node_ms;        // observation stamp -> chunk published (node's)
    std::vector<double> preprocess_ms, inference_ms;
  };
  StreamStats stream(SimEnv& env, const Suite& suite, int t, int e, double rate_hz, double seconds,
                     const volatile bool* stop = nullptr);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// The chunk seed base of episode (t, e), exactly as `smodp eval` computes it.
uint64_t eval_chunk_seed(uint64_t seed, int task, int episode);
uint64_t bimanual_eval_chunk_seed(uint64_t seed, int task, int episode);
// Digest step shared by run_episode and in-process replays: folds one action into `h`.
uint64_t digest_action(uint64_t h, const float* action, int n);

// Accumulates the squared jerk of the hand position an action sequence commands.
class JerkMeter {
 public:
  void add(const float* action);  // the position deltas of one executed action
  double mean_sq() const { return n_ ? sum_ / n_ : 0.0; }

 private:
  double v_[2][3] = {{0, 0, 0}, {0, 0, 0}};  // the previous two velocities
  int seen_ = 0;
  int64_t n_ = 0;
  double sum_ = 0;
};

struct DdsEvalOptions {
  DdsRobotOptions robot;
  int image_size = 0;     // camera resolution; 0: the model's (needs EvalOptions.model)
  int first_episode = 0;  // initial states first_episode .. first_episode + episodes - 1
};

struct DdsEvalResult {
  EvalResult eval;
  std::vector<DdsEpisode> episodes;  // job order: episode-major, then task
  std::vector<int> episode_task, episode_index;
  int seed_mismatches = 0;
  double round_trip_ms_median = 0;
  RealtimeOptions realtime;  // rate_hz 0: lockstep
  std::string to_json() const;
};

// Runs every (task, episode) of `o` in turn through the node. o.model is optional: when set,
// it fixes the camera resolution and is checked like `smodp eval` does; the policy itself
// runs in the node. Throws std::runtime_error (no node, node gone, bad options).
DdsEvalResult evaluate_via_dds(const EvalOptions& o, const DdsEvalOptions& d);

}  // namespace smodp::sim
