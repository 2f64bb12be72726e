// Outgoing messages of the policy node. The chunk and trajectory messages point into storage
// sized once at start, so publishing a chunk copies no arrays on this side.
#include <algorithm>
#include <cstdio>

#include "node_impl.h"

namespace smodp::dds {
namespace {

char* cstr(const std::string& s) {
  return const_cast<char*>(s.c_str());
}

}  // namespace

void PolicyNode::Impl::init_messages() {
  msgs = std::make_unique<Messages>();
  Messages& m = *msgs;
  const int H = mc.horizon, A = mc.action_dim;
  for (int a = 0; a < A; ++a)
    m.names.push_back(cfg.action_names.empty() ? "a" + std::to_string(a) : cfg.action_names[a]);
  for (auto& n : m.names) m.name_ptrs.push_back(cstr(n));
  init_trajectory_points();
  m.traj.header.frame_id = cstr(cfg.frame_id);
  borrow(&m.traj.joint_names, m.name_ptrs.data(), m.name_ptrs.size());
  borrow(&m.traj.points, m.points.data(), m.points.size());
  m.stop.header.frame_id = cstr(cfg.frame_id);
  borrow(&m.stop.joint_names, m.name_ptrs.data(), m.name_ptrs.size());
  m.actions.resize(static_cast<size_t>(H) * A);
  m.experts.resize(static_cast<size_t>(mc.n_layers) * mc.top_k);
  m.gates.resize(m.experts.size());
  m.skill.reserve(256);
  auto& c = m.chunk;
  c.header.frame_id = cstr(cfg.frame_id);
  c.horizon = H;
  c.action_dim = A;
  c.n_exec = mc.n_exec;
  c.dt = static_cast<float>(cfg.dt);
}

void PolicyNode::Impl::publish_chunk(const runtime::ActResult& r, const Request& req,
                                     const TaskSlot& t, uint64_t seed, double inference_ms,
                                     int64_t publish_ns) {
  Messages& m = *msgs;
  const size_t n = static_cast<size_t>(r.horizon) * r.action_dim;
  std::copy(r.actions, r.actions + n, m.actions.begin());
  fill_trajectory_points(r);
  const size_t ne = static_cast<size_t>(r.n_layers) * r.top_k;
  if (r.experts) std::copy(r.experts, r.experts + ne, m.experts.begin());
  if (r.gates) std::copy(r.gates, r.gates + ne, m.gates.begin());
  m.skill.assign(r.skill_label ? r.skill_label : "");

  m.traj.header.stamp = to_time(req.stamp_ns);  // the trajectory starts at the observation
  dds_write(trajectory_writer, &m.traj);

  auto& c = m.chunk;
  c.header.stamp = to_time(publish_ns);
  c.seq = m.seq++;
  c.observation_stamp = to_time(req.stamp_ns);
  c.task_id = t.id;
  c.task = cstr(t.text);
  borrow(&c.actions, m.actions.data(), n);
  c.skill_label = cstr(m.skill);
  c.skill_index = r.skill_index;
  c.skill_cosine = r.skill_cosine;
  c.n_layers = r.n_layers;
  c.top_k = r.top_k;
  borrow(&c.experts, m.experts.data(), r.experts ? ne : 0);
  borrow(&c.gates, m.gates.data(), r.gates ? ne : 0);
  c.chunk_seed = seed;
  c.latency_ms = static_cast<float>((publish_ns - req.stamp_ns) * 1e-6);
  c.preprocess_ms = static_cast<float>(req.preprocess_ms);
  c.inference_ms = static_cast<float>(inference_ms);
  dds_write(chunk_writer, &c);
}

void PolicyNode::Impl::publish_stop() {
  msgs->stop.header.stamp = to_time(now_ns());
  dds_write(trajectory_writer, &msgs->stop);
}

void PolicyNode::Impl::publish_heartbeat() {
  std::string state_name, why, task_text;
  smodp_msgs_msg_dds__Heartbeat_ hb{};
  {
    std::lock_guard<std::mutex> lk(mu);
    hb.state = static_cast<uint8_t>(st);
    state_name = to_string(st);
    why = bounded_text(reason);
    hb.task_id = task.id;
    task_text = task.set ? task.shown : "";
  }
  hb.task = cstr(task_text);
  hb.header.stamp = to_time(now_ns());
  hb.header.frame_id = cstr(cfg.frame_id);
  hb.seq = heartbeat_seq++;
  hb.state_name = cstr(state_name);
  hb.reason = cstr(why);
  hb.chunks = stats.chunks.load();
  hb.clipped_actions = stats.clipped_actions.load();
  const std::string model = bounded_text(model_path);
  hb.model = cstr(model);
  dds_write(heartbeat_writer, &hb);
}

void PolicyNode::Impl::publish_diagnostics() {
  std::vector<std::pair<std::string, std::string>> kv;
  auto num = [](double v) {
    char b[48];
    std::snprintf(b, sizeof(b), "%.3f", v);
    return std::string(b);
  };
  uint8_t level;
  std::string message;
  {
    std::lock_guard<std::mutex> lk(mu);
    level = st == NodeState::kRunning || st == NodeState::kIdle ? 0
            : st == NodeState::kError                           ? 2
                                                                : 1;
    const std::string why = bounded_text(reason);
    message = bounded_text(std::string(to_string(st)) + (why.empty() ? "" : ": " + why));
    std::vector<double> l = latencies_ms;
    std::sort(l.begin(), l.end());
    auto pct = [&](double p) {
      return l.empty() ? 0.0 : l[std::min(l.size() - 1, size_t(p * l.size()))];
    };
    kv = {{"state", to_string(st)},
          {"reason", why},
          {"task", task.set ? task.shown : ""},
          {"task_id", std::to_string(task.id)},
          {"latency_ms_last", num(last_latency_ms)},
          {"latency_ms_p50", num(pct(0.5))},
          {"latency_ms_p99", num(pct(0.99))},
          {"latency_ms_max", num(l.empty() ? 0.0 : l.back())},
          {"preprocess_ms_last", num(last_preprocess_ms)},
          {"inference_ms_last", num(last_inference_ms)},
          {"last_rejection", last_rejection}};
  }
  kv.insert(kv.end(),
            {{"chunks", std::to_string(stats.chunks.load())},
             {"deadline_misses", std::to_string(stats.deadline_misses.load())},
             {"dropped_observations", std::to_string(stats.dropped_observations.load())},
             {"lost_samples", std::to_string(stats.lost_samples.load())},
             {"malformed_images", std::to_string(stats.malformed_images.load())},
             {"malformed_joint_states", std::to_string(stats.malformed_joint_states.load())},
             {"unknown_tasks", std::to_string(stats.unknown_tasks.load())},
             {"policy_errors", std::to_string(stats.policy_errors.load())},
             {"holds", std::to_string(stats.holds.load())},
             {"clipped_actions", std::to_string(stats.clipped_actions.load())},
             {"nonfinite_chunks", std::to_string(stats.nonfinite_chunks.load())}});
  std::vector<diagnostic_msgs_msg_dds__KeyValue_> values(kv.size());
  for (size_t i = 0; i < kv.size(); ++i) {
    values[i].key = cstr(kv[i].first);
    values[i].value = cstr(kv[i].second);
  }
  const std::string name = "smodp_node: policy";
  diagnostic_msgs_msg_dds__DiagnosticStatus_ status{};
  status.level = level;
  status.name = cstr(name);
  status.message = cstr(message);
  status.hardware_id = cstr(cfg.frame_id);
  borrow(&status.values, values.data(), values.size());
  diagnostic_msgs_msg_dds__DiagnosticArray_ arr{};
  arr.header.stamp = to_time(now_ns());
  arr.header.frame_id = cstr(cfg.frame_id);
  borrow(&arr.status, &status, 1);
  dds_write(diag_writer, &arr);
}

}  // namespace smodp::dds
