// What the single-arm and the bimanual collections share: checked HDF5 writing, skill segments
// and their annotations, the label-noise study, and the pool of worker processes.
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim_random.h"
#include "smodp/sim/collect.h"

namespace smodp::sim::collect_io {

// HDF5 helpers; every call is checked so a full disk gives a clear error, not a broken file.
void check(herr_t e, const std::string& what);
void string_attr(hid_t obj, const char* name, const std::string& value);
void number_attr(hid_t obj, const char* name, double value);
// `compress`: gzip, one frame per chunk (random access for training).
void dataset(hid_t parent, const char* name, hid_t file_type, hid_t mem_type,
             const std::vector<hsize_t>& dims, const void* data, bool compress);
// A new file whose close fails while any object in it is still open.
hid_t create_file(const std::string& path);
void close_group(hid_t g, const std::string& what);
// Flushes and closes; throws naming `path` if either fails (e.g. the disk is full).
void finish_file(hid_t f, const std::string& path);

// Skill segments of an episode: runs of equal skill index, as [start, end) steps.
struct Segment {
  int skill, start, end;
};
std::vector<Segment> segments(const std::vector<int>& skill);
// The paper's annotation of one demo, boundaries in seconds at `control_freq`.
nlohmann::json annotation(const std::vector<Segment>& segs, const std::vector<std::string>& labels,
                          double control_freq);
// The label-noise study: other labels for a share of segments, shifted inner boundaries.
void corrupt(std::vector<Segment>& segs, int n_labels, double p_label, double p_shift, Rng& rng);

void write_text(const std::string& path, const std::string& text);
// A collected task for tasks.json and skills.json.
struct CollectedTask {
  std::string name, instruction;
  std::vector<std::string> skills;
};
// annotations.json, tasks.json ([{name, instruction}]) and skills.json (every label, sorted).
void write_lists(const std::string& out_dir, const nlohmann::json& annotations,
                 const std::vector<CollectedTask>& tasks);
// The same, for the collected tasks (indices into suite.tasks) of either robot's suite.
template <typename SuiteT>
void write_suite_lists(const std::string& out_dir, const nlohmann::json& annotations,
                       const SuiteT& suite, const std::vector<int>& tasks) {
  std::vector<CollectedTask> lists;
  for (int t : tasks)
    lists.push_back(
        {suite.tasks[t].name, suite.tasks[t].instruction, suite.tasks[t].skill_labels()});
  write_lists(out_dir, annotations, lists);
}
// Validates the options every collection shares and creates the output directory.
void check_options(const CollectOptions& o);

// What a worker reports for one task: {"annotations", "demos", "failures", "steps", "files"}.
using TaskReport = nlohmann::json;
// Runs `tasks` over worker processes (HDF5 is not thread-safe; OSMesa contexts are made in the
// workers only, never before a fork), `run(task, progress_fd)` per task, one byte on
// progress_fd per demo; `total` demos drive the progress line. Merges the workers' reports
// into `res` and `annotations`; throws std::runtime_error if a worker failed.
void run_workers(const CollectOptions& o, const std::vector<int>& tasks, int total,
                 const std::function<TaskReport(int task, int progress_fd)>& run,
                 CollectResult* res, nlohmann::json* annotations);
// One byte on the progress pipe (-1: none).
void report_progress(int progress_fd);

}  // namespace smodp::sim::collect_io
