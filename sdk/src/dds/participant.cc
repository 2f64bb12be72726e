#include "smodp/dds/participant.h"

#include <time.h>

namespace smodp::dds {

Entity& Entity::operator=(Entity&& o) noexcept {
  if (this != &o) {
    reset();
    e_ = o.e_;
    o.e_ = 0;
  }
  return *this;
}

void Entity::reset() {
  if (e_ > 0) dds_delete(e_);
  e_ = 0;
}

QosProfile sensor_qos(int depth) {
  return {Reliability::kBestEffort, Durability::kVolatile, depth};
}
QosProfile reliable_qos(int depth) {
  return {Reliability::kReliable, Durability::kVolatile, depth};
}
QosProfile latched_qos() {
  return {Reliability::kReliable, Durability::kTransientLocal, 1};
}

dds_entity_t check(dds_entity_t e, const char* what) {
  if (e < 0) throw DdsError(std::string(what) + ": " + dds_strretcode(e));
  return e;
}

namespace {

dds_qos_t* make_qos(const QosProfile& q) {
  dds_qos_t* qos = dds_create_qos();
  if (q.reliability == Reliability::kReliable)
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  else
    dds_qset_reliability(qos, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_durability(qos, q.durability == Durability::kTransientLocal
                               ? DDS_DURABILITY_TRANSIENT_LOCAL
                               : DDS_DURABILITY_VOLATILE);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, q.depth > 0 ? q.depth : 1);
  const dds_data_representation_id_t xcdr1 = DDS_DATA_REPRESENTATION_XCDR1;
  dds_qset_data_representation(qos, 1, &xcdr1);
  return qos;
}

}  // namespace

Participant::Participant(int domain) : domain_(domain) {
  p_ = Entity(check(dds_create_participant(static_cast<dds_domainid_t>(domain), nullptr, nullptr),
                    "dds_create_participant"));
}

dds_entity_t Participant::topic(const dds_topic_descriptor_t* type, const std::string& name) {
  // Cyclone hands out a fresh handle to the same topic for a repeated name and type, so a
  // reader and a writer of one topic in one participant need no bookkeeping here.
  return check(dds_create_topic(p_.get(), type, name.c_str(), nullptr, nullptr),
               ("topic " + name).c_str());
}

dds_entity_t Participant::reader(const dds_topic_descriptor_t* type, const std::string& name,
                                 const QosProfile& q) {
  const dds_entity_t t = topic(type, name);
  dds_qos_t* qos = make_qos(q);
  const dds_entity_t r = dds_create_reader(p_.get(), t, qos, nullptr);
  dds_delete_qos(qos);
  return check(r, ("reader " + name).c_str());
}

dds_entity_t Participant::writer(const dds_topic_descriptor_t* type, const std::string& name,
                                 const QosProfile& q) {
  const dds_entity_t t = topic(type, name);
  dds_qos_t* qos = make_qos(q);
  const dds_entity_t w = dds_create_writer(p_.get(), t, qos, nullptr);
  dds_delete_qos(qos);
  return check(w, ("writer " + name).c_str());
}

int64_t now_ns() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace smodp::dds
