#include "dds_harness.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

namespace smodp::test {

void use_loopback_config() {
  const std::string uri = std::string("file://") + SMODP_SOURCE_DIR + "/sdk/config/cyclonedds.xml";
  setenv("CYCLONEDDS_URI", uri.c_str(), 1);
}

std::string temp_dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() /
                 ("smodp_dds_" + name + "_" + std::to_string(getpid()));
  std::filesystem::create_directories(d);
  return d.string();
}

void run_cli(const std::string& args) {
  const std::string cmd = std::string(SMODP_CLI) + " " + args + " > /dev/null 2>&1";
  ASSERT_EQ(0, std::system(cmd.c_str())) << cmd;
}

std::string make_tiny_model(const std::string& dir, const std::vector<TaskEntry>& tasks,
                            const std::string& config) {
  std::ofstream f(dir + "/tasks.json");
  f << "[";
  for (size_t i = 0; i < tasks.size(); ++i)
    f << (i ? "," : "") << "{\"name\":\"" << tasks[i].name << "\",\"instruction\":\""
      << tasks[i].instruction << "\"}";
  f << "]";
  f.close();
  run_cli("init --config " + config + " --seed 3 -o " + dir + "/tiny.safetensors");
  run_cli("convert " + dir + "/tiny.safetensors -o " + dir + "/tiny.smodp --tasks " + dir +
          "/tasks.json");
  return dir + "/tiny.smodp";
}

std::string write_node_config(const std::string& dir, const std::string& extra) {
  const std::string path = dir + "/node.json";
  std::ofstream f(path);
  f << "{\"heartbeat_hz\": 20, \"diagnostics_hz\": 10, \"verbose\": true" << extra << "}";
  return path;
}

uint64_t NodeProcess::resident_bytes() const {
  std::ifstream f("/proc/" + std::to_string(pid_) + "/status");
  std::string key;
  uint64_t kb = 0;
  while (f >> key)
    if (key == "VmRSS:" && f >> kb) return kb * 1024;
  return 0;
}

NodeProcess::NodeProcess(const std::string& model, const std::string& config, int domain,
                         const std::string& log)
    : log_(log) {
  pid_ = fork();
  if (pid_ == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    const std::string d = std::to_string(domain);
    execl(SMODP_CLI, SMODP_CLI, "node", "--model", model.c_str(), "--config", config.c_str(),
          "--domain", d.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
}

NodeProcess::~NodeProcess() {
  if (pid_ > 0) stop(SIGKILL);
}

bool NodeProcess::running() {
  if (pid_ <= 0) return false;
  int st;
  return waitpid(pid_, &st, WNOHANG) == 0;
}

int NodeProcess::stop(int sig) {
  if (pid_ <= 0) return -1;
  kill(pid_, sig);
  int st = 0;
  waitpid(pid_, &st, 0);
  pid_ = -1;
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

std::string NodeProcess::log() const {
  std::ifstream f(log_);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::vector<std::string> default_camera_topics() {
  return {"rt/robot/agentview/image_raw", "rt/robot/eye_in_hand/image_raw"};
}

FakeRobot::FakeRobot(int domain, const std::vector<std::string>& camera_topics) : p_(domain) {
  for (const auto& topic : camera_topics)
    cam_.push_back(p_.writer(&sensor_msgs_msg_dds__Image__desc, topic, dds::sensor_qos(2)));
  joints_ = p_.writer(&sensor_msgs_msg_dds__JointState__desc, "rt/robot/joint_states",
                      dds::sensor_qos(2));
  task_ = p_.writer(&smodp_msgs_msg_dds__Task__desc, "rt/smodp/task", dds::latched_qos());
  instruction_ =
      p_.writer(&std_msgs_msg_dds__String__desc, "rt/smodp/instruction", dds::reliable_qos(1));
  chunk_ = p_.reader(&smodp_msgs_msg_dds__ActionChunk__desc, "rt/smodp/action_chunk",
                     dds::reliable_qos(50));
  traj_ = p_.reader(&trajectory_msgs_msg_dds__JointTrajectory__desc, "rt/smodp/joint_trajectory",
                    dds::reliable_qos(50));
  hb_ = p_.reader(&smodp_msgs_msg_dds__Heartbeat__desc, "rt/smodp/heartbeat", dds::sensor_qos(50));
  diag_ = p_.reader(&diagnostic_msgs_msg_dds__DiagnosticArray__desc, "rt/diagnostics",
                    dds::reliable_qos(50));
}

namespace {

using Clock = std::chrono::steady_clock;

template <typename Fn>
bool poll_until(double seconds, Fn&& fn) {
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < until) {
    if (fn()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

}  // namespace

bool FakeRobot::wait_node(double seconds) {
  return poll_until(seconds, [&] {
    // The trajectory reader too: a hold's stop trajectory is published once, and a writer
    // not yet matched drops it.
    dds_subscription_matched_status_t a, b, t;
    dds_publication_matched_status_t c;
    return dds_get_subscription_matched_status(chunk_, &a) == 0 && a.current_count > 0 &&
           dds_get_subscription_matched_status(hb_, &b) == 0 && b.current_count > 0 &&
           dds_get_subscription_matched_status(traj_, &t) == 0 && t.current_count > 0 &&
           dds_get_publication_matched_status(joints_, &c) == 0 && c.current_count > 0;
  });
}

void FakeRobot::send_task(const std::string& task, uint32_t id, bool seeded, uint64_t seed) {
  smodp_msgs_msg_dds__Task_ m{};
  m.header.stamp = dds::to_time(dds::now_ns());
  m.header.frame_id = const_cast<char*>("test");
  m.task = const_cast<char*>(task.c_str());
  m.task_id = id;
  m.seeded = seeded;
  m.seed = seed;
  dds_write(task_, &m);
}

void FakeRobot::send_image(int camera, int64_t stamp, int w, int h, const char* enc, int step,
                           const std::vector<uint8_t>& data) {
  sensor_msgs_msg_dds__Image_ m{};
  m.header.stamp = dds::to_time(stamp);
  m.header.frame_id = const_cast<char*>("cam");
  m.width = w;
  m.height = h;
  m.encoding = const_cast<char*>(enc);
  m.step = step;
  dds::borrow(&m.data, const_cast<uint8_t*>(data.data()), data.size());
  dds_write(cam_[camera], &m);
}

void FakeRobot::send_joints(int64_t stamp, const std::vector<double>& pos) {
  sensor_msgs_msg_dds__JointState_ m{};
  m.header.stamp = dds::to_time(stamp);
  m.header.frame_id = const_cast<char*>("base");
  dds::borrow(&m.position, const_cast<double*>(pos.data()), pos.size());
  dds_write(joints_, &m);
}

void FakeRobot::send_instruction(const std::string& text) {
  std_msgs_msg_dds__String_ m{};
  m.data = const_cast<char*>(text.c_str());
  dds_write(instruction_, &m);
}

void FakeRobot::send_observation(int64_t stamp, const std::vector<uint8_t>& rgb, int size,
                                 const std::vector<double>& pos) {
  for (size_t i = 0; i < cam_.size(); ++i)
    send_image(static_cast<int>(i), stamp, size, size, "rgb8", size * 3, rgb);
  send_joints(stamp, pos);
}

bool FakeRobot::wait_chunk(int64_t stamp, double seconds, Chunk* out) {
  return poll_until(seconds, [&] {
    bool got = false;
    dds::take_each<smodp_msgs_msg_dds__ActionChunk_>(chunk_, [&](const auto& c) {
      ++chunks_seen_;
      if (got || (stamp != 0 && dds::to_ns(c.observation_stamp) != stamp)) return;
      got = true;
      out->seq = c.seq;
      out->seed = c.chunk_seed;
      out->obs_stamp = dds::to_ns(c.observation_stamp);
      out->task_id = c.task_id;
      out->horizon = c.horizon;
      out->action_dim = c.action_dim;
      out->n_exec = c.n_exec;
      out->dt = c.dt;
      out->actions.assign(c.actions._buffer, c.actions._buffer + c.actions._length);
      out->experts.assign(c.experts._buffer, c.experts._buffer + c.experts._length);
      out->task = c.task ? c.task : "";
      out->skill = c.skill_label ? c.skill_label : "";
    });
    return got;
  });
}

bool FakeRobot::wait_trajectory(double seconds, Trajectory* out, bool want_empty) {
  return poll_until(seconds, [&] {
    bool got = false;
    dds::take_each<trajectory_msgs_msg_dds__JointTrajectory_>(traj_, [&](const auto& t) {
      if (got || (t.points._length == 0) != want_empty) return;
      got = true;
      out->names.clear();
      for (uint32_t i = 0; i < t.joint_names._length; ++i)
        out->names.push_back(t.joint_names._buffer[i]);
      out->points.clear();
      out->times.clear();
      out->velocities.clear();
      for (uint32_t i = 0; i < t.points._length; ++i) {
        const auto& p = t.points._buffer[i];
        out->points.emplace_back(p.positions._buffer, p.positions._buffer + p.positions._length);
        out->velocities.emplace_back(p.velocities._buffer,
                                     p.velocities._buffer + p.velocities._length);
        out->times.push_back(p.time_from_start.sec + p.time_from_start.nanosec * 1e-9);
      }
      out->stamp = dds::to_ns(t.header.stamp);
    });
    return got;
  });
}

bool FakeRobot::wait_heartbeat(const std::string& state, const std::string& reason, double seconds,
                               Heartbeat* out) {
  return poll_until(seconds, [&] {
    bool got = false;
    dds::take_each<smodp_msgs_msg_dds__Heartbeat_>(hb_, [&](const auto& h) {
      const std::string name = h.state_name ? h.state_name : "";
      const std::string why = h.reason ? h.reason : "";
      if (name != state || why.find(reason) == std::string::npos) return;
      got = true;  // the newest matching one
      if (out) *out = {h.state, name, why, h.task_id, h.clipped_actions};
    });
    return got;
  });
}

bool FakeRobot::wait_task(uint32_t id, double seconds) {
  return poll_until(seconds, [&] {
    bool got = false;
    dds::take_each<smodp_msgs_msg_dds__Heartbeat_>(
        hb_, [&](const auto& h) { got = got || h.task_id == id; });
    return got;
  });
}

bool FakeRobot::wait_diagnostic(const std::string& key, bool (*pred)(const std::string&),
                                double seconds, std::string* value) {
  return poll_until(seconds, [&] {
    bool got = false;
    dds::take_each<diagnostic_msgs_msg_dds__DiagnosticArray_>(diag_, [&](const auto& a) {
      for (uint32_t s = 0; s < a.status._length && !got; ++s) {
        const auto& st = a.status._buffer[s];
        for (uint32_t k = 0; k < st.values._length; ++k) {
          if (key != st.values._buffer[k].key) continue;
          const std::string v = st.values._buffer[k].value;
          if (pred(v)) {
            got = true;
            if (value) *value = v;
          }
        }
      }
    });
    return got;
  });
}

std::vector<uint8_t> test_image(int size, int seed) {
  std::vector<uint8_t> d(static_cast<size_t>(size) * size * 3);
  uint32_t s = 2166136261u ^ static_cast<uint32_t>(seed);
  for (auto& v : d) {
    s = s * 1664525u + 1013904223u;
    v = static_cast<uint8_t>(s >> 24);
  }
  return d;
}

std::vector<double> test_joints(int seed, int n) {
  std::vector<double> p(n);
  for (int i = 0; i < n; ++i) p[i] = 0.01 * (i + 1) + 0.001 * seed;
  return p;
}

}  // namespace smodp::test

namespace smodp::test {

namespace {

size_t text_length(const char* s) {
  return s ? std::strlen(s) : 0;
}

}  // namespace

FakeRobot::Published FakeRobot::count_published(double seconds) {
  Published out;
  poll_until(seconds, [&] {
    dds::take_each<smodp_msgs_msg_dds__Heartbeat_>(hb_, [&](const auto& h) {
      out.heartbeat_stamps_ns.push_back(dds::to_ns(h.header.stamp));
      for (const char* t : {h.state_name, h.reason, h.task, h.model, h.header.frame_id})
        out.longest_text = std::max(out.longest_text, text_length(t));
    });
    dds::take_each<diagnostic_msgs_msg_dds__DiagnosticArray_>(diag_, [&](const auto& a) {
      out.diagnostics_stamps_ns.push_back(dds::to_ns(a.header.stamp));
      for (uint32_t s = 0; s < a.status._length; ++s) {
        const auto& st = a.status._buffer[s];
        for (const char* t : {st.name, st.message, st.hardware_id})
          out.longest_text = std::max(out.longest_text, text_length(t));
        for (uint32_t k = 0; k < st.values._length; ++k) {
          const auto& kv = st.values._buffer[k];
          out.longest_text = std::max(out.longest_text, text_length(kv.value));
          const std::string key = kv.key ? kv.key : "";
          const std::string value = kv.value ? kv.value : "";
          if (key == "last_rejection") out.last_rejection = value;
          if (key == "malformed_images") out.malformed_images = value;
          if (key == "malformed_joint_states") out.malformed_joint_states = value;
          if (key == "unknown_tasks") out.unknown_tasks = value;
        }
      }
    });
    return false;  // count for the whole time
  });
  return out;
}

void FakeRobot::drain_status() {
  dds::take_each<smodp_msgs_msg_dds__Heartbeat_>(hb_, [](const auto&) {});
  dds::take_each<diagnostic_msgs_msg_dds__DiagnosticArray_>(diag_, [](const auto&) {});
}

}  // namespace smodp::test
