// A thin C++ layer over Cyclone DDS's C API: owned entities, the QoS profiles of the robot
// interface (docs/dds.md), stamps, and typed take/write helpers. Every reader and writer is
// XCDR1 so ROS 2 (rmw_cyclonedds_cpp) peers read and write the same bytes.
#pragma once

#include <dds/dds.h>

#include <cstdint>
#include <stdexcept>
#include <string>

#include "smodp/dds/types.h"

namespace smodp::dds {

// Thrown by the setup helpers (never on a hot path) with Cyclone's error text.
class DdsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Owns one DDS entity; deleting it deletes its children (readers, writers, conditions).
class Entity {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t e) : e_(e) {}
  Entity(Entity&& o) noexcept : e_(o.e_) { o.e_ = 0; }
  Entity& operator=(Entity&& o) noexcept;
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;
  ~Entity() { reset(); }
  void reset();
  dds_entity_t get() const { return e_; }
  explicit operator bool() const { return e_ > 0; }

 private:
  dds_entity_t e_ = 0;
};

enum class Reliability { kBestEffort, kReliable };
enum class Durability { kVolatile, kTransientLocal };

struct QosProfile {
  Reliability reliability = Reliability::kReliable;
  Durability durability = Durability::kVolatile;
  int depth = 1;  // KEEP_LAST depth
};

// The profiles the robot interface uses (docs/dds.md): sensor streams are best effort like
// ROS 2's sensor-data profile; chunks and diagnostics reliable; the task latched.
QosProfile sensor_qos(int depth);
QosProfile reliable_qos(int depth);
QosProfile latched_qos();

dds_entity_t check(dds_entity_t e, const char* what);

class Participant {
 public:
  // Creates a participant on `domain` (the configuration comes from CYCLONEDDS_URI, as
  // always with Cyclone). Throws DdsError on failure.
  explicit Participant(int domain);
  dds_entity_t get() const { return p_.get(); }
  int domain() const { return domain_; }

  dds_entity_t reader(const dds_topic_descriptor_t* type, const std::string& topic,
                      const QosProfile& q);
  dds_entity_t writer(const dds_topic_descriptor_t* type, const std::string& topic,
                      const QosProfile& q);

 private:
  dds_entity_t topic(const dds_topic_descriptor_t* type, const std::string& name);
  Entity p_;
  int domain_;
};

// Wall-clock stamps, as ROS 2 writes them (CLOCK_REALTIME).
int64_t now_ns();
inline int64_t to_ns(const builtin_interfaces_msg_dds__Time_& t) {
  return static_cast<int64_t>(t.sec) * 1000000000 + t.nanosec;
}
inline builtin_interfaces_msg_dds__Time_ to_time(int64_t ns) {
  builtin_interfaces_msg_dds__Time_ t;
  t.sec = static_cast<int32_t>(ns / 1000000000);
  t.nanosec = static_cast<uint32_t>(ns % 1000000000);
  return t;
}
inline builtin_interfaces_msg_dds__Duration_ to_duration(double seconds) {
  const int64_t ns = static_cast<int64_t>(seconds * 1e9 + 0.5);
  builtin_interfaces_msg_dds__Duration_ d;
  d.sec = static_cast<int32_t>(ns / 1000000000);
  d.nanosec = static_cast<uint32_t>(ns % 1000000000);
  return d;
}

// Points a DDS sequence at caller-owned storage (nothing is copied or freed by DDS on write).
template <typename Seq, typename T>
void borrow(Seq* seq, T* data, size_t n) {
  seq->_maximum = static_cast<uint32_t>(n);
  seq->_length = static_cast<uint32_t>(n);
  seq->_buffer = data;
  seq->_release = false;
}

// Takes up to one loaned sample per call; `fn(sample)` runs for each valid sample, and the
// loan is returned afterwards. Returns how many valid samples were handled.
template <typename T, typename Fn>
int take_each(dds_entity_t reader, Fn&& fn) {
  int handled = 0;
  for (;;) {
    void* buf[1] = {nullptr};
    dds_sample_info_t info[1];
    const dds_return_t n = dds_take(reader, buf, info, 1, 1);
    if (n <= 0) break;
    if (info[0].valid_data) {
      fn(*static_cast<const T*>(buf[0]));
      ++handled;
    }
    dds_return_loan(reader, buf, n);
  }
  return handled;
}

}  // namespace smodp::dds
