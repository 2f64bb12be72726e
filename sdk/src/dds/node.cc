#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "node_impl.h"
#include "smodp/models/text_encoder.h"

namespace smodp::dds {
namespace {

constexpr int kJointRing = 32;
constexpr size_t kLatencyRing = 512;
constexpr dds_duration_t kTick = DDS_MSECS(20);

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string secs(double s) {
  char b[48];
  std::snprintf(b, sizeof(b), "%.3f s", s);
  return b;
}

}  // namespace

PolicyNode::Impl::Impl(const std::string& path, const NodeConfig& c)
    : cfg(c), model_path(path), participant(c.domain) {
  sdk::RunnerOptions ro;
  if (!runtime::parse_kernel_path(cfg.kernel.c_str(), &ro.policy.kernel))
    throw std::runtime_error("node: unknown kernel '" + cfg.kernel + "'");
  if (const auto s = sdk::PolicyRunner::load(path, ro, &runner); !s.ok())
    throw std::runtime_error(s.message);
  mc = runner->config();
  if (static_cast<int>(cfg.cameras.size()) != mc.n_views)
    throw std::runtime_error("node: the config names " + std::to_string(cfg.cameras.size()) +
                             " cameras but the model has " + std::to_string(mc.n_views) + " views");
  if (!cfg.action_names.empty() && static_cast<int>(cfg.action_names.size()) != mc.action_dim)
    throw std::runtime_error("node: action_names has " + std::to_string(cfg.action_names.size()) +
                             " names, the model's action_dim is " + std::to_string(mc.action_dim));
  if (!cfg.joint_names.empty() && static_cast<int>(cfg.joint_names.size()) != mc.proprio_dim)
    throw std::runtime_error("node: joint_names has " + std::to_string(cfg.joint_names.size()) +
                             " names, the model's proprio_dim is " +
                             std::to_string(mc.proprio_dim));
  const size_t frame = static_cast<size_t>(mc.image_size) * mc.image_size * 3;
  cams.resize(cfg.cameras.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    CameraSlot& cam = cams[i];
    cam.cfg = cfg.cameras[i];
    cam.pre = std::make_unique<sdk::Preprocessor>(
        sdk::CameraOptions{mc.image_size, cam.cfg.crop, cam.cfg.flip_vertical});
    cam.frames.assign(mc.n_frames, std::vector<uint8_t>(frame));
    cam.scratch.resize(frame);
    cam.reader = participant.reader(&sensor_msgs_msg_dds__Image__desc, cam.cfg.topic,
                                    sensor_qos(cfg.sensor_depth));
  }
  joints.resize(kJointRing);
  for (auto& j : joints) j.values.resize(mc.proprio_dim);
  joint_tmp.resize(mc.proprio_dim);
  request_proprio.resize(mc.proprio_dim);
  task.embedding.resize(mc.text_dim);
  latencies_ms.reserve(kLatencyRing);
  in_images.resize(frame * mc.n_views * mc.n_frames);
  request_images.resize(in_images.size());
  in_ptrs.resize(static_cast<size_t>(mc.n_views) * mc.n_frames);
  for (size_t i = 0; i < in_ptrs.size(); ++i) in_ptrs[i] = in_images.data() + i * frame;
  in_proprio.resize(mc.proprio_dim);
  init_limits();
  in_goal.resize(mc.text_dim);

  joint_reader = participant.reader(&sensor_msgs_msg_dds__JointState__desc, cfg.joint_states_topic,
                                    sensor_qos(cfg.sensor_depth));
  task_reader = participant.reader(&smodp_msgs_msg_dds__Task__desc, cfg.task_topic, latched_qos());
  instruction_reader =
      participant.reader(&std_msgs_msg_dds__String__desc, cfg.instruction_topic, reliable_qos(1));
  trajectory_writer = participant.writer(&trajectory_msgs_msg_dds__JointTrajectory__desc,
                                         cfg.trajectory_topic, reliable_qos(cfg.chunk_depth));
  chunk_writer = participant.writer(&smodp_msgs_msg_dds__ActionChunk__desc, cfg.chunk_topic,
                                    reliable_qos(cfg.chunk_depth));
  heartbeat_writer =
      participant.writer(&smodp_msgs_msg_dds__Heartbeat__desc, cfg.heartbeat_topic, sensor_qos(1));
  diag_writer = participant.writer(&diagnostic_msgs_msg_dds__DiagnosticArray__desc,
                                   cfg.diagnostics_topic, reliable_qos(10));
  guard = check(dds_create_guardcondition(participant.get()), "guard condition");
  waitset = check(dds_create_waitset(participant.get()), "waitset");
  check(dds_waitset_attach(waitset, guard, 0), "waitset attach");
  std::vector<dds_entity_t> readers = {joint_reader, task_reader, instruction_reader};
  for (const auto& cam : cams) readers.push_back(cam.reader);
  for (dds_entity_t r : readers) {
    const dds_entity_t rc = check(dds_create_readcondition(r, DDS_ANY_STATE), "read condition");
    check(dds_waitset_attach(waitset, rc, r), "waitset attach");
  }
  init_messages();
  if (!cfg.default_task.empty()) on_task(cfg.default_task, 0, false, 0);
}

PolicyNode::Impl::~Impl() = default;

void PolicyNode::Impl::set_state(NodeState s, const std::string& why) {
  // Called with `mu` held.
  if (s == st) {
    // Only the details changed (an age ticking up): the next periodic heartbeat carries them.
    reason = why;
    return;
  }
  const bool entering_hold = s == NodeState::kHold && st != NodeState::kHold;
  if (entering_hold) stats.holds++;
  if (s == NodeState::kRunning && st != NodeState::kRunning) running_since_ns = now_ns();
  st = s;
  reason = why;
  state_dirty = true;
  if (cfg.verbose) log_limit.log("state", to_string(s) + (why.empty() ? "" : ": " + why));
  // An empty trajectory is how ROS controllers are told to stop following the last one.
  if (entering_hold) publish_stop();
}

void PolicyNode::Impl::on_image(CameraSlot& cam, const sensor_msgs_msg_dds__Image_& m) {
  sdk::FrameView fv;
  fv.data = m.data._buffer;
  fv.size = m.data._length;
  fv.width = static_cast<int>(std::min<uint32_t>(m.width, 1u << 30));
  fv.height = static_cast<int>(std::min<uint32_t>(m.height, 1u << 30));
  fv.step = static_cast<int>(std::min<uint32_t>(m.step, 1u << 30));
  fv.encoding = m.encoding ? m.encoding : "";
  const auto t0 = std::chrono::steady_clock::now();
  std::string why;
  // Preprocess outside the lock into the camera's scratch, then publish it into the history.
  if (!cam.pre->run(fv, cam.scratch.data(), &why)) {
    // Counted, remembered and left for the next periodic diagnostics: a burst of bad frames
    // must not turn into a burst of publications.
    stats.malformed_images++;
    std::lock_guard<std::mutex> lk(mu);
    cam.last_error = bounded_text(why, kMaxTextBytes / 2);
    cam.reject_ns = now_ns();
    last_rejection = bounded_text("camera " + cam.cfg.name + ": " + cam.last_error);
    if (cfg.verbose) log_limit.log("rejected image", "rejected " + last_rejection);
    return;
  }
  const double pre_ms = ms_since(t0);
  std::lock_guard<std::mutex> lk(mu);
  const int F = mc.n_frames;
  if (cam.stamp_ns == 0 || cam.refill) {
    cam.refill = false;
    for (int f = 0; f < F; ++f)
      std::copy(cam.scratch.begin(), cam.scratch.end(), cam.frames[f].begin());
  } else {
    for (int f = 0; f + 1 < F; ++f) cam.frames[f].swap(cam.frames[f + 1]);
    cam.frames[F - 1].swap(cam.scratch);
  }
  cam.stamp_ns = to_ns(m.header.stamp);
  cam.receive_ns = now_ns();
  cam.preprocess_ms = pre_ms;
}

void PolicyNode::Impl::on_joint_state(const sensor_msgs_msg_dds__JointState_& m) {
  const int P = mc.proprio_dim;
  std::lock_guard<std::mutex> lk(mu);
  float* vals = joint_tmp.data();
  const std::string why =
      check_joint_state(m.name._buffer, m.name._length, m.position._buffer, m.position._length,
                        cfg.joint_names, P, vals);
  if (!why.empty()) {
    stats.malformed_joint_states++;
    joint_error = why;
    joint_reject_ns = now_ns();
    last_rejection = bounded_text("joint states: " + why);
    if (cfg.verbose) log_limit.log("rejected joint state", "rejected " + last_rejection);
    return;  // the ring slot is overwritten by the next valid sample
  }
  JointSample& js = joints[joint_next];
  std::copy(vals, vals + P, js.values.begin());
  js.stamp_ns = to_ns(m.header.stamp);
  js.receive_ns = joint_receive_ns = now_ns();
  joint_next = (joint_next + 1) % kJointRing;
  joint_count = std::min(joint_count + 1, kJointRing);
}

void PolicyNode::Impl::on_task(const std::string& text, uint32_t id, bool seeded, uint64_t seed) {
  int index = runner->find_task(text);
  std::lock_guard<std::mutex> lk(mu);
  if (task.set && task.text == text && task.id == id) return;  // a repeat of the current task
  if (index < 0 && cfg.unknown_task == UnknownTask::kReject) {
    stats.unknown_tasks++;
    last_rejection = describe_unknown_task(text, runner->view().task_count());
    if (cfg.verbose) log_limit.log("rejected task", "rejected " + last_rejection);
    return;
  }
  task.set = true;
  task.text = text;
  task.shown = bounded_text(text);
  task.id = id;
  task.index = index;
  if (index < 0) {  // the built-in encoder, as `smodp eval` does for tasks outside the table
    const std::vector<float> e = models::lexical_embedding(text, mc.text_dim);
    std::copy(e.begin(), e.end(), task.embedding.begin());
  }
  task.base_seed = seeded ? seed : cfg.seed;
  task.chunks = 0;
  // Only observations newer than the switch belong to the new task.
  last_used_stamp = 0;
  for (auto& c : cams) {
    last_used_stamp = std::max(last_used_stamp, c.stamp_ns);
    c.refill = true;  // a new episode's history starts with its first frame repeated
  }
  state_dirty = true;
  if (cfg.verbose)
    log_limit.log("task", "task '" + bounded_text(text, kMaxQuotedBytes) + "' (id " +
                              std::to_string(id) + ", table index " + std::to_string(index) + ")");
}

// With `mu` held: hands the newest synchronised, fresh observation to the policy thread.
void PolicyNode::Impl::try_trigger(int64_t now) {
  if (!task.set || joint_count == 0) return;
  const CameraSlot& ref = cams[0];
  if (ref.stamp_ns == 0 || ref.stamp_ns <= last_used_stamp) return;
  const int64_t tol = static_cast<int64_t>(cfg.sync_tolerance * 1e9);
  // Streams published together can arrive in any order: while a stream's newest sample is
  // older than the reference frame, give it until sync_tolerance after that frame arrived
  // before settling for the older sample.
  const bool settled = now - ref.receive_ns > tol;
  for (size_t i = 1; i < cams.size(); ++i) {
    if (cams[i].stamp_ns == 0) return;
    if (cams[i].stamp_ns < ref.stamp_ns && !settled) return wait_until(ref.receive_ns + tol);
    if (std::llabs(cams[i].stamp_ns - ref.stamp_ns) > tol) {
      sync_problem = "camera " + cams[i].cfg.name + " is " +
                     secs((cams[i].stamp_ns - ref.stamp_ns) * 1e-9) + " from " + ref.cfg.name;
      return;
    }
  }
  int64_t newest_joint = 0;
  for (int k = 0; k < joint_count; ++k) newest_joint = std::max(newest_joint, joints[k].stamp_ns);
  if (newest_joint < ref.stamp_ns && !settled) return wait_until(ref.receive_ns + tol);
  int best = -1;
  int64_t best_d = 0;
  for (int k = 0; k < joint_count; ++k) {
    const int64_t d = std::llabs(joints[k].stamp_ns - ref.stamp_ns);
    if (best < 0 || d < best_d) best = k, best_d = d;
  }
  if (best_d > tol) {
    sync_problem = "no joint state within " + secs(cfg.sync_tolerance) + " of " + ref.cfg.name +
                   " (nearest " + secs(best_d * 1e-9) + ")";
    return;
  }
  if (now - ref.stamp_ns > static_cast<int64_t>(cfg.max_age * 1e9))
    return;  // update_state says why
  sync_problem.clear();
  if (request.pending) stats.dropped_observations++;
  request.pending = true;
  request.stamp_ns = ref.stamp_ns;
  request.joint = best;
  std::copy(joints[best].values.begin(), joints[best].values.end(), request_proprio.begin());
  request.receive_ns = ref.receive_ns;
  for (const auto& c : cams) request.receive_ns = std::max(request.receive_ns, c.receive_ns);
  request.receive_ns = std::max(request.receive_ns, joints[best].receive_ns);
  request.preprocess_ms = 0;
  for (const auto& c : cams) request.preprocess_ms += c.preprocess_ms;
  // The frames of this observation, not whatever arrives before the policy thread is free.
  const size_t frame = cams[0].frames[0].size();
  const int F = mc.n_frames;
  for (size_t v = 0; v < cams.size(); ++v)
    for (int f = 0; f < F; ++f)
      std::copy(cams[v].frames[f].begin(), cams[v].frames[f].end(),
                request_images.begin() + (v * F + f) * frame);
  last_used_stamp = ref.stamp_ns;
  cv.notify_one();
}

// With `mu` held: IDLE / WAITING / HOLD / RUNNING from what has (not) arrived and how old it is.
void PolicyNode::Impl::update_state(int64_t now) {
  if (!task.set) return set_state(NodeState::kIdle, "no task");
  const int64_t max_age = static_cast<int64_t>(cfg.max_age * 1e9);
  bool any = joint_count > 0;
  for (const auto& c : cams) any = any || c.stamp_ns != 0;
  std::string why;
  for (const auto& c : cams) {
    // A stream that goes quiet because its samples are being rejected is held for the
    // rejection, which is what the robot has to fix, not for the staleness it causes.
    const bool rejecting = c.reject_ns > c.receive_ns;
    if (c.stamp_ns == 0) {
      why = "camera " + c.cfg.name + ": no frame received" +
            (c.last_error.empty() ? "" : " (last rejected: " + c.last_error + ")");
      break;
    }
    if (now - c.stamp_ns > max_age) {
      why = rejecting ? "camera " + c.cfg.name + ": frames rejected (" + c.last_error +
                            "); newest valid frame " + secs((now - c.stamp_ns) * 1e-9) + " old"
                      : "camera " + c.cfg.name + " stale: newest frame " +
                            secs((now - c.stamp_ns) * 1e-9) + " old (max_age " +
                            secs(cfg.max_age) + ")";
      break;
    }
  }
  if (why.empty()) why = joint_problem(now, max_age);
  if (why.empty() && !sync_problem.empty() &&
      now - std::max(last_chunk_ns, running_since_ns) > max_age)
    why = "no synchronised observation: " + sync_problem;
  if (why.empty()) return set_state(NodeState::kRunning, "");
  set_state(any ? NodeState::kHold : NodeState::kWaiting, why);
}

std::string PolicyNode::Impl::joint_problem(int64_t now, int64_t max_age) const {
  const std::string rejected = joint_reject_ns > joint_receive_ns
                                   ? "joint states rejected (" + bounded_text(joint_error, 128) + ")"
                                   : "";
  int64_t newest = 0;
  for (int k = 0; k < joint_count; ++k) newest = std::max(newest, joints[k].stamp_ns);
  if (joint_count == 0) return rejected.empty() ? "joint states: none received" : rejected;
  if (now - newest <= max_age) return "";
  const std::string age = secs((now - newest) * 1e-9) + " old";
  return rejected.empty() ? "joint states stale: newest " + age
                          : rejected + "; newest valid " + age;
}

void PolicyNode::Impl::wait_until(int64_t t) {
  if (wake_at == 0 || t < wake_at) wake_at = t;
}

void PolicyNode::Impl::receive_loop() {
  PublishSchedule heartbeats(static_cast<int64_t>(1e9 / cfg.heartbeat_hz));
  PublishSchedule diagnostics(static_cast<int64_t>(1e9 / cfg.diagnostics_hz));
  dds_attach_t triggered[16];
  for (;;) {
    dds_duration_t timeout = kTick;
    {
      std::lock_guard<std::mutex> lk(mu);
      if (wake_at != 0)
        timeout = std::max<dds_duration_t>(0, std::min(timeout, wake_at - now_ns()));
      wake_at = 0;
    }
    dds_waitset_wait(waitset, triggered, 16, timeout);
    {
      std::lock_guard<std::mutex> lk(mu);
      if (stopping) break;
    }
    // Tasks first: observations taken in the same pass then already belong to the new task.
    take_each<smodp_msgs_msg_dds__Task_>(task_reader, [&](const auto& m) {
      on_task(m.task ? m.task : "", m.task_id, m.seeded, m.seed);
    });
    take_each<std_msgs_msg_dds__String_>(
        instruction_reader, [&](const auto& m) { on_task(m.data ? m.data : "", 0, false, 0); });
    for (auto& cam : cams)
      take_each<sensor_msgs_msg_dds__Image_>(cam.reader, [&](const auto& m) { on_image(cam, m); });
    take_each<sensor_msgs_msg_dds__JointState_>(joint_reader,
                                                [&](const auto& m) { on_joint_state(m); });
    dds_sample_lost_status_t lost;
    for (auto& cam : cams)
      if (dds_get_sample_lost_status(cam.reader, &lost) == DDS_RETCODE_OK)
        stats.lost_samples += lost.total_count_change;
    if (dds_get_sample_lost_status(joint_reader, &lost) == DDS_RETCODE_OK)
      stats.lost_samples += lost.total_count_change;
    const int64_t now = now_ns();
    bool dirty;
    {
      std::lock_guard<std::mutex> lk(mu);
      try_trigger(now);
      update_state(now);
      dirty = state_dirty;
      state_dirty = false;
    }
    if (heartbeats.due(now, dirty)) publish_heartbeat();
    if (diagnostics.due(now, dirty)) publish_diagnostics();
  }
}

void PolicyNode::Impl::policy_loop() {
  const size_t frame = static_cast<size_t>(mc.image_size) * mc.image_size * 3;
  const int64_t min_period = cfg.max_rate_hz > 0 ? static_cast<int64_t>(1e9 / cfg.max_rate_hz) : 0;
  int64_t last_start = 0;
  TaskSlot t;  // only text, id and index are used; the goal itself is copied into in_goal
  for (;;) {
    Request req;
    uint64_t seed;
    {
      std::unique_lock<std::mutex> lk(mu);
      cv.wait(lk, [&] { return stopping || request.pending; });
      if (stopping) break;
      req = request;
      request.pending = false;
      in_images.swap(request_images);  // no copy, no allocation: both were sized at start
      for (size_t i = 0; i < in_ptrs.size(); ++i) in_ptrs[i] = in_images.data() + i * frame;
      std::copy(request_proprio.begin(), request_proprio.end(), in_proprio.begin());
      if (task.index < 0) std::copy(task.embedding.begin(), task.embedding.end(), in_goal.begin());
      t.text.assign(task.shown);  // bounded; reuses capacity after the first chunk
      t.id = task.id;
      t.index = task.index;
      seed = task.base_seed + task.chunks;
      task.chunks++;
    }
    if (min_period > 0 && last_start != 0) {
      const int64_t wait = last_start + min_period - now_ns();
      if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
    }
    last_start = now_ns();
    runtime::Observation obs;
    obs.images = in_ptrs.data();
    obs.image_count = static_cast<int>(in_ptrs.size());
    obs.image_width = obs.image_height = mc.image_size;
    obs.proprio = in_proprio.data();
    obs.proprio_dim = mc.proprio_dim;
    const runtime::Goal goal = t.index >= 0 ? runtime::Goal::task(t.index)
                                            : runtime::Goal::raw(in_goal.data(), mc.text_dim);
    runtime::ActResult res;
    const auto t0 = std::chrono::steady_clock::now();
    const runtime::Status s = runner->act(obs, goal, seed, &res);
    const double inference_ms = ms_since(t0);
    if (!s.ok()) {
      stats.policy_errors++;
      std::lock_guard<std::mutex> lk(mu);
      last_rejection =
          bounded_text(std::string("policy: ") + runtime::to_string(s.code) + ": " + s.message);
      if (cfg.verbose) log_limit.log("policy error", last_rejection);
      continue;
    }
    emulate_delay();
    if (!limit_chunk(&res, req.stamp_ns)) {
      publish_stop();  // the robot holds rather than receive a NaN
      continue;
    }
    const int64_t pub = now_ns();
    publish_chunk(res, req, t, seed, inference_ms, pub);
    const double latency = (pub - req.stamp_ns) * 1e-6;
    const double deadline = cfg.deadline_ms > 0 ? cfg.deadline_ms : mc.n_exec * cfg.dt * 1000.0;
    if (latency > deadline) stats.deadline_misses++;
    stats.chunks++;
    std::lock_guard<std::mutex> lk(mu);
    last_chunk_ns = pub;
    last_latency_ms = latency;
    last_inference_ms = inference_ms;
    last_preprocess_ms = req.preprocess_ms;
    if (latencies_ms.size() < kLatencyRing)
      latencies_ms.push_back(latency);
    else
      latencies_ms[latency_next] = latency;
    latency_next = (latency_next + 1) % kLatencyRing;
  }
}

PolicyNode::PolicyNode(const std::string& model_path, const NodeConfig& cfg)
    : impl_(new Impl(model_path, cfg)) {}

PolicyNode::~PolicyNode() {
  stop();
}

void PolicyNode::start() {
  if (impl_->started) return;
  impl_->started = true;
  impl_->receiver = std::thread([this] { impl_->receive_loop(); });
  impl_->worker = std::thread([this] { impl_->policy_loop(); });
}

void PolicyNode::stop() {
  if (!impl_ || !impl_->started) return;
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    if (impl_->stopping) return;
    impl_->stopping = true;
  }
  impl_->cv.notify_all();
  dds_set_guardcondition(impl_->guard, true);
  if (impl_->receiver.joinable()) impl_->receiver.join();
  if (impl_->worker.joinable()) impl_->worker.join();
}

NodeState PolicyNode::state() const {
  std::lock_guard<std::mutex> lk(impl_->mu);
  return impl_->st;
}

const NodeStats& PolicyNode::stats() const {
  return impl_->stats;
}

}  // namespace smodp::dds
