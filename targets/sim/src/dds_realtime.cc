// The simulated robot as a real one runs: a controller at a fixed rate that never waits for
// the policy. The SDK's scheduler owns the chunks; the node computes asynchronously.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <thread>

#include "dds_robot_impl.h"
#include "smodp/sdk/action_limits.h"

namespace smodp::sim {
namespace {

sdk::SchedulerOptions scheduler_options(const RealtimeOptions& r) {
  if (r.horizon <= 0 || r.n_exec <= 0 || r.n_exec > r.horizon)
    throw std::runtime_error("sim: real-time execution needs the model's horizon and n_exec");
  sdk::SchedulerOptions o;
  o.action_dim = 7;
  o.max_horizon = r.horizon;
  o.dt = 1.0 / r.rate_hz;
  o.threshold_actions = r.threshold_actions >= 0 ? r.threshold_actions : r.horizon - r.n_exec;
  o.latency_aware = r.latency_aware;
  o.merge = r.merge;
  o.ensemble_k = r.ensemble_k;
  o.blend_steps = r.blend_steps;
  o.hold.keep_last = {6};  // holding keeps the gripper as it is; the hand stops
  return o;
}

sdk::LimitsOptions limits_options() {
  sdk::LimitsOptions o;
  o.action_dim = 7;
  o.min.assign(7, -1.0f);  // the simulator's action range
  o.max.assign(7, 1.0f);
  o.hold.keep_last = {6};
  return o;
}

// Sleeps until `t` (ns, now_ns's clock), taking every chunk that arrives meanwhile.
template <typename F>
void wait_taking_chunks(dds_entity_t waitset, int64_t t, F&& take) {
  for (;;) {
    take();
    const int64_t left = t - now_ns();
    if (left <= 0) return;
    dds_attach_t trig[1];
    dds_waitset_wait(waitset, trig, 1, left);
  }
}

}  // namespace

void JerkMeter::add(const float* a) {
  const double dt = 1.0 / kControlFreq;
  double v[3];
  for (int d = 0; d < 3; ++d) {
    const double x = std::isfinite(a[d]) ? std::min(1.0, std::max(-1.0, double(a[d]))) : 0.0;
    v[d] = x * kPositionScale / dt;  // what the simulator executes: clipped, NaN as 0
  }
  if (seen_ >= 2) {
    double j2 = 0;
    for (int d = 0; d < 3; ++d) {
      const double j = (v[d] - 2 * v_[1][d] + v_[0][d]) / (dt * dt);
      j2 += j * j;
    }
    sum_ += j2;
    n_++;
  }
  for (int d = 0; d < 3; ++d) {
    v_[0][d] = v_[1][d];
    v_[1][d] = v[d];
  }
  seen_++;
}

DdsEpisode DdsRobot::run_realtime_episode(SimEnv& env, const Suite& suite, int t, int e,
                                          uint64_t seed) {
  Impl& I = *impl_;
  if (I.opts.robot != "single")
    throw std::runtime_error("sim: real-time execution (--rate) drives the single arm only");
  const RealtimeOptions& ro = I.opts.realtime;
  sdk::ActionScheduler sched(scheduler_options(ro));
  sdk::ActionLimits limits(limits_options());
  DdsEpisode out;
  out.action_digest = 0xcbf29ce484222325ULL;
  const uint32_t task_id = I.send_task(suite.tasks[t].instruction, eval_chunk_seed(seed, t, e));
  env.reset(initial_state(suite, t, e));
  Observation ob;
  JerkMeter jerk;
  const int64_t period = static_cast<int64_t>(std::llround(1e9 / ro.rate_hz));
  const int64_t give_up = static_cast<int64_t>(I.opts.give_up * 1e9);
  std::vector<int64_t> asked;  // stamps of requests not answered yet
  int64_t tick_time = now_ns(), last_chunk = tick_time;
  bool started = false;
  auto take = [&] {
    dds::take_each<smodp_msgs_msg_dds__ActionChunk_>(I.chunk_reader, [&](const auto& c) {
      const int64_t s = dds::to_ns(c.observation_stamp);
      auto it = std::find(asked.begin(), asked.end(), s);
      if (c.task_id != task_id || it == asked.end() || c.action_dim != 7) return;
      if (c.actions._length != c.horizon * c.action_dim) return;
      asked.erase(it);
      const int64_t now = now_ns();
      last_chunk = now;
      out.chunks++;
      out.round_trip_ms.push_back((now - s) * 1e-6);
      out.inference_ms.push_back(c.inference_ms);
      // The robot rests until its first plan arrives, so none of that plan is stale: the
      // controller's clock starts with it.
      if (!started) sched.reset(now);
      const auto r =
          sched.add_chunk(c.actions._buffer, static_cast<int>(c.horizon), started ? s : now, now);
      started = true;
      if (I.opts.verbose)
        std::fprintf(stderr, "sim: chunk of %.1f ms ago: %s, %d planned\n", (now - s) * 1e-6,
                     r == sdk::ChunkResult::kMerged ? "merged" : "dropped", sched.remaining());
    });
  };
  auto request = [&] {
    env.observe(&ob);  // the state this tick's action is applied to
    const int64_t stamp = now_ns();
    I.publish_observation(ob, stamp);
    sched.on_request(stamp);
    if (asked.size() >= 8) asked.erase(asked.begin());  // long-lost requests
    asked.push_back(stamp);
    return stamp;
  };
  auto check_alive = [&] {
    if (now_ns() - last_chunk > give_up)
      throw std::runtime_error("sim: no action chunk for " + std::to_string(I.opts.give_up) +
                               " s; is a node serving domain " + std::to_string(I.opts.domain) +
                               "?");
  };
  // Start: the first observation (which also renders the scene once, slow the first time),
  // sent again if unanswered, until a plan arrives.
  for (int64_t sent = request(); !started; check_alive()) {
    wait_taking_chunks(I.waitset, now_ns() + 20000000, take);
    if (!started && now_ns() - sent > static_cast<int64_t>(I.opts.chunk_timeout * 1e9)) {
      sent = request();
      out.republished++;
    }
  }
  tick_time = now_ns();
  float a[7];
  while (!env.done()) {
    take();
    if (sched.should_request(tick_time)) {
      const int64_t stamp = request();
      if (I.opts.verbose)
        std::fprintf(stderr, "sim: step %d: request (%d planned, threshold %d, %.1f ms late)\n",
                     env.steps(), sched.remaining(), sched.threshold(), (stamp - tick_time) * 1e-6);
    }
    if (sched.tick(tick_time, a) == sdk::TickResult::kHold) out.no_action_steps++;
    if (limits.apply(a, a) == sdk::LimitResult::kClipped) out.clipped_actions++;
    out.action_digest = digest_action(out.action_digest, a, 7);
    jerk.add(a);
    env.step(a);
    check_alive();
    tick_time += period;
    if (now_ns() - tick_time > period) {
      // More than a period behind (a descheduled process): like a real controller, skip the
      // missed ticks rather than run them back to back; the scheduler drops their actions.
      out.late_ticks++;
      tick_time = now_ns();
    }
    wait_taking_chunks(I.waitset, tick_time, take);
  }
  const auto& st = sched.stats();
  out.stale_chunks = static_cast<int>(st.stale_chunks);
  out.stale_actions = static_cast<int>(st.stale_actions);
  out.republished += static_cast<int>(st.request_timeouts);
  out.mean_sq_jerk = jerk.mean_sq();
  out.success = env.success();
  out.steps = env.steps();
  env.hand_position(out.hand);
  return out;
}

}  // namespace smodp::sim
