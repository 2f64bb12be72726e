#include "collect_common.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>

#include "progress_line.h"
#include "smodp/models/atomic_file.h"

namespace smodp::sim::collect_io {

using nlohmann::json;

void check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("sim collect: HDF5 error writing " + what);
}

void string_attr(hid_t obj, const char* name, const std::string& value) {
  const hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, value.size() + 1);
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
  check(H5Awrite(attr, type, value.c_str()), name);
  check(H5Aclose(attr), name), H5Sclose(space), H5Tclose(type);
}

void number_attr(hid_t obj, const char* name, double value) {
  const hid_t space = H5Screate(H5S_SCALAR);
  const hid_t attr = H5Acreate2(obj, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT);
  check(H5Awrite(attr, H5T_NATIVE_DOUBLE, &value), name);
  check(H5Aclose(attr), name), H5Sclose(space);
}

void dataset(hid_t parent, const char* name, hid_t file_type, hid_t mem_type,
             const std::vector<hsize_t>& dims, const void* data, bool compress) {
  const hid_t space = H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr);
  const hid_t plist = H5Pcreate(H5P_DATASET_CREATE);
  if (compress && dims[0] > 0) {
    std::vector<hsize_t> chunk = dims;
    chunk[0] = 1;  // one frame per chunk: random access for training
    H5Pset_chunk(plist, static_cast<int>(chunk.size()), chunk.data());
    H5Pset_deflate(plist, 4);
  }
  const hid_t ds = H5Dcreate2(parent, name, file_type, space, H5P_DEFAULT, plist, H5P_DEFAULT);
  if (ds < 0) throw std::runtime_error(std::string("sim collect: cannot create dataset ") + name);
  check(H5Dwrite(ds, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), name);
  // A compressed dataset's chunks reach the disk only when it is closed: a full disk shows here.
  check(H5Dclose(ds), name), H5Pclose(plist), H5Sclose(space);
}

hid_t create_file(const std::string& path) {
  // H5F_CLOSE_SEMI: closing the file with an object still open fails instead of deferring the
  // flush to the process's exit, where its errors would go unseen after the file was committed.
  const hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
  H5Pset_fclose_degree(fapl, H5F_CLOSE_SEMI);
  const hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl);
  H5Pclose(fapl);
  if (f < 0) throw std::runtime_error("sim collect: cannot create " + path);
  return f;
}

void close_group(hid_t g, const std::string& what) {
  check(H5Gclose(g), what);
}

void finish_file(hid_t f, const std::string& path) {
  if (H5Fflush(f, H5F_SCOPE_LOCAL) < 0 || H5Fclose(f) < 0)
    throw std::runtime_error("sim collect: cannot finish " + path);
}

std::vector<Segment> segments(const std::vector<int>& skill) {
  std::vector<Segment> out;
  for (int t = 0; t < static_cast<int>(skill.size()); ++t) {
    if (out.empty() || out.back().skill != skill[t])
      out.push_back({skill[t], t, t + 1});
    else
      out.back().end = t + 1;
  }
  return out;
}

json annotation(const std::vector<Segment>& segs, const std::vector<std::string>& labels,
                double control_freq) {
  json details = json::array();
  for (size_t i = 0; i < segs.size(); ++i)
    details.push_back(
        {{"skill_number", i + 1},
         {"temporal_boundary", {segs[i].start / control_freq, segs[i].end / control_freq}},
         {"description", labels[segs[i].skill]}});
  return {{"task_skill_count", segs.size()}, {"skill_details", details}};
}

void corrupt(std::vector<Segment>& segs, int n_labels, double p_label, double p_shift, Rng& rng) {
  for (auto& s : segs)
    if (n_labels > 1 && rng.unit() < p_label) {
      int other = static_cast<int>(rng.below(n_labels - 1));
      s.skill = other >= s.skill ? other + 1 : other;
    }
  for (size_t i = 1; i < segs.size(); ++i)
    if (rng.unit() < p_shift) {
      const int shift = static_cast<int>(rng.below(21)) - 10;
      const int b = std::clamp(segs[i].start + shift, segs[i - 1].start + 1, segs[i].end - 1);
      segs[i - 1].end = segs[i].start = b;
    }
}

void write_text(const std::string& path, const std::string& text) {
  models::write_file_atomic(path, text + "\n");
}

void write_lists(const std::string& out_dir, const json& annotations,
                 const std::vector<CollectedTask>& tasks) {
  json task_list = json::array();
  std::set<std::string> skills;
  for (const auto& t : tasks) {
    task_list.push_back({{"name", t.name}, {"instruction", t.instruction}});
    skills.insert(t.skills.begin(), t.skills.end());
  }
  write_text(out_dir + "/annotations.json", annotations.dump(1));
  write_text(out_dir + "/tasks.json", task_list.dump(1));
  write_text(out_dir + "/skills.json",
             json(std::vector<std::string>(skills.begin(), skills.end())).dump(1));
}

void check_options(const CollectOptions& o) {
  if (o.out_dir.empty()) throw std::runtime_error("sim collect: no output directory");
  if (o.demos_per_task <= 0) throw std::runtime_error("sim collect: --demos must be positive");
  if (o.image_size < 16 || o.image_size > 512)
    throw std::runtime_error("sim collect: --image-size must be in [16, 512]");
  std::error_code mkdir_error;
  std::filesystem::create_directories(o.out_dir, mkdir_error);
  if (mkdir_error)
    throw std::runtime_error("sim collect: cannot create " + o.out_dir + ": " +
                             mkdir_error.message());
}

void report_progress(int progress_fd) {
  if (progress_fd < 0) return;
  const char c = 1;
  if (::write(progress_fd, &c, 1) != 1) {
  }
}

namespace {

// The parent's side: one progress line per demo byte until every worker closed the pipe.
void follow_progress(const CollectOptions& o, int fd, int total) {
  const auto t0 = std::chrono::steady_clock::now();
  int done = 0;
  char buf[64];
  ssize_t n;
  ProgressLine progress(o.progress, total);
  while ((n = ::read(fd, buf, sizeof(buf))) > 0) {
    for (ssize_t i = 0; i < n; ++i) {
      ++done;
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const int w = 30, filled = total ? w * done / total : w;
      progress.update(done, "sim collect %s: [%s%s] %d/%d demos  %.0f s", o.suite.c_str(),
                      std::string(filled, '#').c_str(), std::string(w - filled, '.').c_str(), done,
                      total, s);
    }
  }
  progress.finish();
}

}  // namespace

void run_workers(const CollectOptions& o, const std::vector<int>& tasks, int total,
                 const std::function<TaskReport(int, int)>& run, CollectResult* res,
                 json* annotations) {
  int workers = o.workers > 0 ? o.workers : static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
  workers = std::max(1, std::min(workers, static_cast<int>(tasks.size())));
  // Each worker writes its tasks' files and a JSON of their reports; a pipe carries progress.
  int pipe_fd[2];
  if (::pipe(pipe_fd) != 0) throw std::runtime_error("sim collect: pipe failed");
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    const pid_t pid = ::fork();
    if (pid < 0) throw std::runtime_error("sim collect: fork failed");
    if (pid == 0) {
      ::close(pipe_fd[0]);
      int rc = 0;
      try {
        json part = json::object();
        for (size_t i = w; i < tasks.size(); i += workers)
          part[std::to_string(tasks[i])] = run(tasks[i], pipe_fd[1]);
        write_text(o.out_dir + "/.collect_part_" + std::to_string(w) + ".json", part.dump());
      } catch (const std::exception& e) {
        std::fprintf(stderr, "\n%s\n", e.what());
        rc = 1;
      }
      ::close(pipe_fd[1]);
      ::_exit(rc);
    }
    pids.push_back(pid);
  }
  ::close(pipe_fd[1]);
  follow_progress(o, pipe_fd[0], total);
  ::close(pipe_fd[0]);
  bool failed = false;
  for (pid_t p : pids) {
    int status = 0;
    ::waitpid(p, &status, 0);
    failed = failed || !WIFEXITED(status) || WEXITSTATUS(status) != 0;
  }
  const auto part_path = [&](int w) {
    return o.out_dir + "/.collect_part_" + std::to_string(w) + ".json";
  };
  if (failed) {
    // The workers that finished leave complete task files; their reports are only scratch.
    for (int w = 0; w < workers; ++w) std::remove(part_path(w).c_str());
    throw std::runtime_error("sim collect: a worker failed (see above)");
  }
  for (int w = 0; w < workers; ++w) {
    const std::string p = part_path(w);
    std::ifstream f(p);
    const json part = json::parse(f);
    std::remove(p.c_str());
    for (auto it = part.begin(); it != part.end(); ++it) {
      for (auto a = it.value()["annotations"].begin(); a != it.value()["annotations"].end(); ++a)
        (*annotations)[a.key()] = a.value();
      res->demos += it.value()["demos"].get<int>();
      res->expert_failures += it.value()["failures"].get<int>();
      res->steps += it.value()["steps"].get<int64_t>();
      for (const auto& file : it.value()["files"]) res->files.push_back(file.get<std::string>());
    }
  }
  std::sort(res->files.begin(), res->files.end());
}

}  // namespace smodp::sim::collect_io
