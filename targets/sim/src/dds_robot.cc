#include "smodp/sim/dds_robot.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "dds_robot_impl.h"
#include "sim_random.h"
#include "smodp/sim/bimanual_env.h"

namespace smodp::sim {

uint64_t eval_chunk_seed(uint64_t seed, int task, int episode) {
  return hash_seed("eval", seed, static_cast<uint64_t>(task) << 32 | episode);
}

uint64_t digest_action(uint64_t h, const float* a, int n) {
  for (int i = 0; i < n; ++i) {
    uint32_t bits;
    std::memcpy(&bits, &a[i], 4);
    for (int b = 0; b < 4; ++b) h = (h ^ ((bits >> (8 * b)) & 0xff)) * 0x100000001b3ULL;
  }
  return h;
}

uint64_t bimanual_eval_chunk_seed(uint64_t seed, int task, int episode) {
  return hash_seed("eval_bimanual", seed, static_cast<uint64_t>(task) << 32 | episode);
}

DdsRobot::Impl::Impl(const DdsRobotOptions& o) : opts(o), p(o.domain) {
  if (o.robot != "single" && o.robot != "bimanual")
    throw std::runtime_error("sim: unknown robot '" + o.robot + "' (single, bimanual)");
  const auto sensor = dds::sensor_qos(2);
  std::vector<std::string> topics;
  if (o.robot == "single") {
    topics = {o.agentview_topic, o.eye_in_hand_topic};
    cam_frame = {"agentview", "eye_in_hand"};
  } else {
    for (const char* cam : kBimanualCameras) {
      topics.push_back(std::string("rt/robot/") + cam + "/image_raw");
      cam_frame.push_back(cam);
    }
  }
  for (const auto& topic : topics)
    cam_writer.push_back(p.writer(&sensor_msgs_msg_dds__Image__desc, topic, sensor));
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

void DdsRobot::Impl::publish_images(const uint8_t* const* images, int S, int64_t stamp) {
  const bool bgr = opts.encoding == "bgr8";
  for (size_t v = 0; v < cam_writer.size(); ++v) {
    const uint8_t* data = images[v];
    const size_t n = static_cast<size_t>(S) * S * 3;
    if (bgr) {  // what many camera drivers deliver; the node converts back
      bgr_buf.assign(data, data + n);
      for (size_t i = 0; i < n; i += 3) std::swap(bgr_buf[i], bgr_buf[i + 2]);
      data = bgr_buf.data();
    }
    sensor_msgs_msg_dds__Image_ m{};
    m.header.stamp = dds::to_time(stamp);
    m.header.frame_id = const_cast<char*>(cam_frame[v].c_str());
    m.height = m.width = S;
    m.encoding = const_cast<char*>(bgr ? "bgr8" : "rgb8");
    m.step = S * 3;
    dds::borrow(&m.data, const_cast<uint8_t*>(data), n);
    dds_write(cam_writer[v], &m);  // copies the sample: bgr_buf may be reused
  }
}

void DdsRobot::Impl::publish_joints(const char* const* names, const double* pos, int n,
                                    int64_t stamp) {
  sensor_msgs_msg_dds__JointState_ js{};
  js.header.stamp = dds::to_time(stamp);
  js.header.frame_id = const_cast<char*>("base");
  dds::borrow(&js.name, const_cast<char**>(names), n);
  dds::borrow(&js.position, const_cast<double*>(pos), n);
  dds_write(joint_writer, &js);
}

void DdsRobot::Impl::publish_observation(const Observation& ob, int64_t stamp) {
  const uint8_t* images[2] = {ob.agentview.data(), ob.eye_in_hand.data()};
  publish_images(images, ob.image_size, stamp);
  double pos[9];
  for (int i = 0; i < 7; ++i) pos[i] = ob.joint_states[i];
  pos[7] = ob.gripper_states[0];
  pos[8] = ob.gripper_states[1];
  publish_joints(kJointNames, pos, 9, stamp);
}

uint32_t DdsRobot::Impl::send_task(const std::string& instruction, uint64_t base) {
  const uint32_t id = next_task_id++;
  smodp_msgs_msg_dds__Task_ m{};
  m.header.stamp = dds::to_time(now_ns());
  m.header.frame_id = const_cast<char*>("sim");
  // The instruction: the node finds it in the model's task table (by name or instruction) or
  // embeds it, exactly as the in-process eval does.
  m.task = const_cast<char*>(instruction.c_str());
  m.task_id = id;
  m.seeded = true;
  m.seed = base;
  dds_write(task_writer, &m);
  if (!wait_task_ack(id, 5.0) && opts.verbose)
    std::fprintf(stderr, "sim: no heartbeat acknowledged task %u; going on\n", id);
  return id;
}

bool DdsRobot::Impl::wait_task_ack(uint32_t task_id, double seconds) {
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

void DdsRobot::Impl::request_chunk(uint32_t task_id, uint64_t expected_seed,
                                   const std::function<void(int64_t)>& publish,
                                   ReceivedChunk* got_chunk, DdsEpisode* out) {
  int64_t stamp = now_ns();
  publish(stamp);
  int64_t sent = stamp, last_any = stamp;
  const int64_t give_up = static_cast<int64_t>(opts.give_up * 1e9);
  bool got = false;
  while (!got) {
    const double timeout_s = std::max(opts.chunk_timeout, 3e-3 * worst_ms);
    dds_attach_t trig[1];
    dds_waitset_wait(waitset, trig, 1, DDS_MSECS(20));
    dds::take_each<smodp_msgs_msg_dds__ActionChunk_>(chunk_reader, [&](const auto& c) {
      last_any = now_ns();
      if (got || c.task_id != task_id || dds::to_ns(c.observation_stamp) != stamp) return;
      if (c.actions._length != c.horizon * c.action_dim || c.action_dim == 0) return;
      got = true;
      got_chunk->action_dim = static_cast<int>(c.action_dim);
      got_chunk->actions.assign(c.actions._buffer, c.actions._buffer + c.actions._length);
      got_chunk->n_exec = opts.n_exec > 0 ? std::min<int>(opts.n_exec, c.horizon) : c.n_exec;
      if (c.chunk_seed != expected_seed) out->seed_mismatches++;
      const double rt = (now_ns() - sent) * 1e-6;
      worst_ms = std::max(worst_ms, rt);
      out->round_trip_ms.push_back(rt);
      out->inference_ms.push_back(c.inference_ms);
      out->preprocess_ms.push_back(c.preprocess_ms);
    });
    if (got) break;
    const int64_t now = now_ns();
    if (now - std::max(last_any, sent) > give_up && now - stamp > give_up)
      throw std::runtime_error("sim: no action chunk for " + std::to_string(opts.give_up) +
                               " s; is a node serving domain " + std::to_string(opts.domain) + "?");
    if (now - sent > static_cast<int64_t>(timeout_s * 1e9)) {
      // Lost on the way (best effort) or the node restarted: the same state, stamped now.
      stamp = sent = now;
      publish(stamp);
      out->republished++;
      if (opts.verbose) std::fprintf(stderr, "sim: observation sent again\n");
    }
  }
  out->chunks++;
  if (got_chunk->n_exec <= 0) throw std::runtime_error("sim: chunk with n_exec 0");
}

DdsRobot::DdsRobot(const DdsRobotOptions& opts) : impl_(new Impl(opts)) {}
DdsRobot::~DdsRobot() = default;

bool DdsRobot::wait_for_node(double seconds) {
  const int64_t until = now_ns() + static_cast<int64_t>(seconds * 1e9);
  while (now_ns() < until) {
    dds_subscription_matched_status_t st;
    if (dds_get_subscription_matched_status(impl_->chunk_reader, &st) == DDS_RETCODE_OK &&
        st.current_count > 0)
      return true;
    dds_sleepfor(DDS_MSECS(10));
  }
  return false;
}

DdsEpisode DdsRobot::run_episode(SimEnv& env, const Suite& suite, int t, int e, uint64_t seed) {
  if (impl_->opts.realtime.rate_hz > 0) return run_realtime_episode(env, suite, t, e, seed);
  Impl& I = *impl_;
  if (I.opts.robot != "single") throw std::runtime_error("sim: this robot is not the single arm");
  DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  const uint64_t base = eval_chunk_seed(seed, t, e);
  const uint32_t task_id = I.send_task(suite.tasks[t].instruction, base);
  env.reset(initial_state(suite, t, e));
  Observation ob;
  ReceivedChunk chunk;
  int in_chunk = 0;
  JerkMeter jerk;
  while (!env.done()) {
    if (in_chunk >= chunk.n_exec) {
      env.observe(&ob);
      I.request_chunk(
          task_id, base + static_cast<uint64_t>(out.chunks),
          [&](int64_t stamp) { I.publish_observation(ob, stamp); }, &chunk, &out);
      in_chunk = 0;
      if (chunk.action_dim != 7)
        throw std::runtime_error("sim: the node plans " + std::to_string(chunk.action_dim) +
                                 "-D actions; the single arm takes 7 (is it a bimanual model?)");
    }
    const int A = chunk.action_dim;
    const float* a = chunk.actions.data() + static_cast<size_t>(in_chunk) * A;
    out.action_digest = digest_action(out.action_digest, a, A);
    jerk.add(a);
    env.step(a);
    ++in_chunk;
  }
  out.mean_sq_jerk = jerk.mean_sq();
  out.success = env.success();
  out.steps = env.steps();
  env.hand_position(out.hand);
  return out;
}

DdsRobot::StreamStats DdsRobot::stream(SimEnv& env, const Suite& suite, int t, int e,
                                       double rate_hz, double seconds, const volatile bool* stop) {
  Impl& I = *impl_;
  if (I.opts.robot != "single")
    throw std::runtime_error("sim: streaming (--rate) drives the single arm only");
  StreamStats st;
  const uint32_t task_id = I.next_task_id++;
  smodp_msgs_msg_dds__Task_ m{};
  m.header.stamp = dds::to_time(now_ns());
  m.task = const_cast<char*>(suite.tasks[t].instruction.c_str());
  m.task_id = task_id;
  dds_write(I.task_writer, &m);
  I.wait_task_ack(task_id, 5.0);
  env.reset(initial_state(suite, t, e));
  const int64_t period = static_cast<int64_t>(1e9 / rate_hz);
  const int64_t start = now_ns(), end = start + static_cast<int64_t>(seconds * 1e9);
  // Stamps of observations still waiting for their chunk, oldest first.
  std::vector<int64_t> waiting;
  std::vector<float> chunk(7, 0.0f);
  int64_t chunk_stamp = 0, next = start;
  int A = 7, H = 1;
  Observation ob;
  auto drain = [&] {
    dds::take_each<smodp_msgs_msg_dds__ActionChunk_>(I.chunk_reader, [&](const auto& c) {
      if (c.task_id != task_id || c.action_dim == 0) return;
      const int64_t s = dds::to_ns(c.observation_stamp);
      auto it = std::find(waiting.begin(), waiting.end(), s);
      if (it == waiting.end()) return;
      st.round_trip_ms.push_back((now_ns() - s) * 1e-6);
      st.node_ms.push_back(c.latency_ms);
      st.preprocess_ms.push_back(c.preprocess_ms);
      st.inference_ms.push_back(c.inference_ms);
      // The node plans on the newest observation only: older unanswered ones got no chunk
      // and count as missing.
      st.missing += it - waiting.begin();
      waiting.erase(waiting.begin(), it + 1);
      st.chunks++;
      A = static_cast<int>(c.action_dim);
      H = static_cast<int>(c.horizon);
      chunk.assign(c.actions._buffer, c.actions._buffer + c.actions._length);
      chunk_stamp = s;
    });
  };
  while (now_ns() < end && !(stop && *stop)) {
    env.observe(&ob);
    const int64_t stamp = now_ns();
    I.publish_observation(ob, stamp);
    waiting.push_back(stamp);
    st.observations++;
    while (now_ns() < next + period) {
      dds_attach_t trig[1];
      dds_waitset_wait(I.waitset, trig, 1, std::max<int64_t>(0, next + period - now_ns()));
      drain();
    }
    next += period;
    // The action meant for now: i steps after the chunk's observation.
    int i = chunk_stamp ? static_cast<int>((now_ns() - chunk_stamp) / period) : 0;
    i = std::min(std::max(i, 0), H - 1);
    env.step(chunk.data() + static_cast<size_t>(i) * A);
    if (env.done()) {
      env.reset(initial_state(suite, t, e + static_cast<int>(++st.episodes)));
    }
  }
  // Give the last observations time to be answered before counting them missing.
  const int64_t grace = now_ns() + 2000000000LL;
  while (!waiting.empty() && now_ns() < grace) {
    dds_attach_t trig[1];
    dds_waitset_wait(I.waitset, trig, 1, DDS_MSECS(20));
    drain();
  }
  st.missing += static_cast<int64_t>(waiting.size());
  return st;
}

}  // namespace smodp::sim
