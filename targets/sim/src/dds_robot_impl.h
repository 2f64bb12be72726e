// DdsRobot's internals, shared by dds_robot.cc (lockstep, streaming) and dds_realtime.cc (a
// fixed-rate controller executing chunks through the SDK's scheduler).
#pragma once

#include <algorithm>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "smodp/dds/participant.h"
#include "smodp/sim/dds_robot.h"

namespace smodp::sim {

using smodp::dds::now_ns;

inline const char* const kJointNames[9] = {"hand_x",  "hand_y",      "hand_z",
                                           "hand_qw", "hand_qx",     "hand_qy",
                                           "hand_qz", "finger_left", "finger_right"};

// The bimanual robot's joint names, as sdk/config/node_bimanual.json gives them (ALOHA's).
inline const char* const kBimanualJointNames[14] = {
    "left_waist",         "left_shoulder",     "left_elbow",         "left_forearm_roll",
    "left_wrist_angle",   "left_wrist_rotate", "left_gripper",       "right_waist",
    "right_shoulder",     "right_elbow",       "right_forearm_roll", "right_wrist_angle",
    "right_wrist_rotate", "right_gripper"};

// A chunk received in lockstep: its actions and how many of them to execute.
struct ReceivedChunk {
  std::vector<float> actions;
  int action_dim = 0, n_exec = 0;
};

struct DdsRobot::Impl {
  explicit Impl(const DdsRobotOptions& o);

  // The robot's cameras (in the order the node's config lists them) and joint states, all
  // stamped `stamp`.
  void publish_images(const uint8_t* const* images, int S, int64_t stamp);
  void publish_joints(const char* const* names, const double* pos, int n, int64_t stamp);
  void publish_observation(const Observation& ob, int64_t stamp);

  // Sends `task` seeded with `base` under a new task id and waits until the node reports it.
  uint32_t send_task(const std::string& instruction, uint64_t base);
  // Waits for a heartbeat that reports `task_id`; false on timeout.
  bool wait_task_ack(uint32_t task_id, double seconds);

  // Lockstep: `publish(stamp)` sends the observation; waits for the chunk answering it,
  // sending the same observation again stamped afresh after chunk_timeout. Counts the chunk's
  // timing into `out` and a seed other than `expected_seed` as a mismatch. Throws if no chunk
  // at all arrives for give_up seconds.
  void request_chunk(uint32_t task_id, uint64_t expected_seed,
                     const std::function<void(int64_t)>& publish, ReceivedChunk* got,
                     DdsEpisode* out);

  DdsRobotOptions opts;
  dds::Participant p;
  std::vector<dds_entity_t> cam_writer;
  std::vector<std::string> cam_frame;  // frame_id per camera
  dds_entity_t joint_writer = 0, task_writer = 0, chunk_reader = 0, heartbeat_reader = 0;
  dds_entity_t waitset = 0;
  uint32_t next_task_id = 1;
  double worst_ms = 0;  // the slowest round trip so far: a slow node is not asked twice
  std::vector<uint8_t> bgr_buf;
};

}  // namespace smodp::sim
