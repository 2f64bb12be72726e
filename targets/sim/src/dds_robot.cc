#include "smodp/sim/dds_robot.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "dds_robot_impl.h"
#include "sim_random.h"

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
  const Task& task = suite.tasks[t];
  DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  const uint64_t base = eval_chunk_seed(seed, t, e);
  const uint32_t task_id = I.next_task_id++;
  {
    smodp_msgs_msg_dds__Task_ m{};
    m.header.stamp = dds::to_time(now_ns());
    m.header.frame_id = const_cast<char*>("sim");
    // The instruction: the node finds it in the model's task table (by name or instruction)
    // or embeds it, exactly as the in-process eval does.
    m.task = const_cast<char*>(task.instruction.c_str());
    m.task_id = task_id;
    m.seeded = true;
    m.seed = base;
    dds_write(I.task_writer, &m);
  }
  if (!I.wait_task_ack(task_id, 5.0) && I.opts.verbose)
    std::fprintf(stderr, "sim: no heartbeat acknowledged task %u; going on\n", task_id);
  env.reset(initial_state(suite, t, e));
  Observation ob;
  std::vector<float> chunk;
  int n_exec = 0, in_chunk = 0, A = 7;
  double worst_ms = 0;
  JerkMeter jerk;
  while (!env.done()) {
    if (in_chunk >= n_exec) {
      env.observe(&ob);
      int64_t stamp = now_ns();
      I.publish_observation(ob, stamp);
      int64_t sent = stamp, last_any = stamp;
      bool got = false;
      while (!got) {
        // Wait longer than the slowest chunk so far, so a slow node is not asked twice.
        const double timeout_s = std::max(I.opts.chunk_timeout, 3e-3 * worst_ms);
        dds_attach_t trig[1];
        dds_waitset_wait(I.waitset, trig, 1, DDS_MSECS(20));
        dds::take_each<smodp_msgs_msg_dds__ActionChunk_>(I.chunk_reader, [&](const auto& c) {
          last_any = now_ns();
          if (got || c.task_id != task_id || dds::to_ns(c.observation_stamp) != stamp) return;
          if (c.actions._length != c.horizon * c.action_dim || c.action_dim == 0) return;
          got = true;
          A = static_cast<int>(c.action_dim);
          chunk.assign(c.actions._buffer, c.actions._buffer + c.actions._length);
          n_exec = I.opts.n_exec > 0 ? std::min<int>(I.opts.n_exec, c.horizon) : c.n_exec;
          if (c.chunk_seed != base + static_cast<uint64_t>(out.chunks)) out.seed_mismatches++;
          const double rt = (now_ns() - sent) * 1e-6;
          worst_ms = std::max(worst_ms, rt);
          out.round_trip_ms.push_back(rt);
          out.inference_ms.push_back(c.inference_ms);
          out.preprocess_ms.push_back(c.preprocess_ms);
        });
        if (got) break;
        const int64_t now = now_ns();
        if (now - std::max(last_any, sent) > static_cast<int64_t>(I.opts.give_up * 1e9) &&
            now - stamp > static_cast<int64_t>(I.opts.give_up * 1e9))
          throw std::runtime_error("sim: no action chunk for " + std::to_string(I.opts.give_up) +
                                   " s; is a node serving domain " + std::to_string(I.opts.domain) +
                                   "?");
        if (now - sent > static_cast<int64_t>(timeout_s * 1e9)) {
          // Lost on the way (best effort) or the node restarted: the same state, stamped now.
          stamp = sent = now;
          I.publish_observation(ob, stamp);
          out.republished++;
          if (I.opts.verbose) std::fprintf(stderr, "sim: observation sent again\n");
        }
      }
      out.chunks++;
      in_chunk = 0;
      if (n_exec <= 0) throw std::runtime_error("sim: chunk with n_exec 0");
    }
    const float* a = chunk.data() + static_cast<size_t>(in_chunk) * A;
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
