// DdsRobot's internals, shared by dds_robot.cc (lockstep, streaming) and dds_realtime.cc (a
// fixed-rate controller executing chunks through the SDK's scheduler).
#pragma once

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "smodp/dds/participant.h"
#include "smodp/sim/dds_robot.h"

namespace smodp::sim {

using smodp::dds::now_ns;

inline const char* const kJointNames[9] = {"hand_x",  "hand_y",      "hand_z",
                                           "hand_qw", "hand_qx",     "hand_qy",
                                           "hand_qz", "finger_left", "finger_right"};

struct DdsRobot::Impl {
  explicit Impl(const DdsRobotOptions& o) : opts(o), p(o.domain) {
    const auto sensor = dds::sensor_qos(2);
    cam_writer[0] = p.writer(&sensor_msgs_msg_dds__Image__desc, o.agentview_topic, sensor);
    cam_writer[1] = p.writer(&sensor_msgs_msg_dds__Image__desc, o.eye_in_hand_topic, sensor);
    joint_writer = p.writer(&sensor_msgs_msg_dds__JointState__desc, o.joint_states_topic, sensor);
    task_writer = p.writer(&smodp_msgs_msg_dds__Task__desc, o.task_topic, dds::latched_qos());
    chunk_reader =
        p.reader(&smodp_msgs_msg_dds__ActionChunk__desc, o.chunk_topic, dds::reliable_qos(10));
    heartbeat_reader =
        p.reader(&smodp_msgs_msg_dds__Heartbeat__desc, o.heartbeat_topic, dds::sensor_qos(4));
    waitset = dds::check(dds_create_waitset(p.get()), "waitset");
    const dds_entity_t rc =
        dds::check(dds_create_readcondition(chunk_reader, DDS_ANY_STATE), "read condition");
    dds::check(dds_waitset_attach(waitset, rc, 0), "waitset attach");
    next_task_id = static_cast<uint32_t>(now_ns() / 1000000) | 1u;
  }

  void publish_observation(const Observation& ob, int64_t stamp) {
    const int S = ob.image_size;
    std::vector<uint8_t>* imgs[2] = {const_cast<std::vector<uint8_t>*>(&ob.agentview),
                                     const_cast<std::vector<uint8_t>*>(&ob.eye_in_hand)};
    const bool bgr = opts.encoding == "bgr8";
    const char* frame_ids[2] = {"agentview", "eye_in_hand"};
    for (int v = 0; v < 2; ++v) {
      uint8_t* data = imgs[v]->data();
      if (bgr) {  // what many camera drivers deliver; the node converts back
        bgr_buf[v].assign(imgs[v]->begin(), imgs[v]->end());
        for (size_t i = 0; i < bgr_buf[v].size(); i += 3)
          std::swap(bgr_buf[v][i], bgr_buf[v][i + 2]);
        data = bgr_buf[v].data();
      }
      sensor_msgs_msg_dds__Image_ m{};
      m.header.stamp = dds::to_time(stamp);
      m.header.frame_id = const_cast<char*>(frame_ids[v]);
      m.height = m.width = S;
      m.encoding = const_cast<char*>(bgr ? "bgr8" : "rgb8");
      m.step = S * 3;
      dds::borrow(&m.data, data, static_cast<size_t>(S) * S * 3);
      dds_write(cam_writer[v], &m);
    }
    double pos[9];
    for (int i = 0; i < 7; ++i) pos[i] = ob.joint_states[i];
    pos[7] = ob.gripper_states[0];
    pos[8] = ob.gripper_states[1];
    sensor_msgs_msg_dds__JointState_ js{};
    js.header.stamp = dds::to_time(stamp);
    js.header.frame_id = const_cast<char*>("base");
    dds::borrow(&js.name, const_cast<char**>(kJointNames), 9);
    dds::borrow(&js.position, pos, 9);
    dds_write(joint_writer, &js);
  }

  // Sends `task` seeded with `base` under a new task id and waits until the node reports it.
  uint32_t send_task(const Task& task, uint64_t base) {
    const uint32_t id = next_task_id++;
    smodp_msgs_msg_dds__Task_ m{};
    m.header.stamp = dds::to_time(now_ns());
    m.header.frame_id = const_cast<char*>("sim");
    m.task = const_cast<char*>(task.instruction.c_str());
    m.task_id = id;
    m.seeded = true;
    m.seed = base;
    dds_write(task_writer, &m);
    if (!wait_task_ack(id, 5.0) && opts.verbose)
      std::fprintf(stderr, "sim: no heartbeat acknowledged task %u; going on\n", id);
    return id;
  }

  // Waits for a heartbeat that reports `task_id`; false on timeout.
  bool wait_task_ack(uint32_t task_id, double seconds) {
    const int64_t until = now_ns() + static_cast<int64_t>(seconds * 1e9);
    while (now_ns() < until) {
      bool acked = false;
      dds::take_each<smodp_msgs_msg_dds__Heartbeat_>(
          heartbeat_reader, [&](const auto& hb) { acked = acked || hb.task_id == task_id; });
      if (acked) return true;
      dds_sleepfor(DDS_MSECS(2));
    }
    return false;
  }

  DdsRobotOptions opts;
  dds::Participant p;
  dds_entity_t cam_writer[2] = {0, 0};
  dds_entity_t joint_writer = 0, task_writer = 0, chunk_reader = 0, heartbeat_reader = 0;
  dds_entity_t waitset = 0;
  uint32_t next_task_id = 1;
  std::vector<uint8_t> bgr_buf[2];
};

}  // namespace smodp::sim
