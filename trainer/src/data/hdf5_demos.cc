// HDF5 demonstrations in LIBERO's or ALOHA's layout, read with the HDF5 C API.
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "smodp/trainer/data.h"

namespace smodp::trainer {
namespace {

namespace fs = std::filesystem;

// Closes an HDF5 handle with the right function when it goes out of scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

[[noreturn]] void fail(const std::string& where, const std::string& what) {
  throw DataError(where + ": " + what);
}

bool link_exists(hid_t loc, const std::string& path) {
  // H5Lexists fails (negative) when an intermediate group is missing; treat that as absent.
  size_t pos = 0;
  while (true) {
    pos = path.find('/', pos + 1);
    const std::string part = path.substr(0, pos);
    if (H5Lexists(loc, part.c_str(), H5P_DEFAULT) <= 0) return false;
    if (pos == std::string::npos) return true;
  }
}

// Reads a string attribute (fixed or variable length); false if there is none.
bool read_string_attr(hid_t obj, const char* name, std::string* out) {
  if (H5Aexists(obj, name) <= 0) return false;
  Handle attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  if (!attr.ok()) return false;
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING) return false;
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if (H5Sget_simple_extent_npoints(space.get()) != 1) return false;
  if (H5Tis_variable_str(type.get()) > 0) {
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    H5Tset_cset(mem.get(), H5Tget_cset(type.get()));
    char* s = nullptr;
    if (H5Aread(attr.get(), mem.get(), &s) < 0) return false;
    *out = s ? s : "";
    H5free_memory(s);
    return true;
  }
  const size_t n = H5Tget_size(type.get());
  std::string buf(n, '\0');
  if (H5Aread(attr.get(), type.get(), buf.data()) < 0) return false;
  buf.resize(std::strlen(buf.c_str()));
  *out = buf;
  return true;
}

bool read_number_attr(hid_t obj, const char* name, double* out) {
  if (H5Aexists(obj, name) <= 0) return false;
  Handle attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) return false;
  Handle space(H5Aget_space(attr.get()), H5Sclose);
  if (H5Sget_simple_extent_npoints(space.get()) != 1) return false;
  return H5Aread(attr.get(), H5T_NATIVE_DOUBLE, out) >= 0;
}

// The language instruction: data.attrs["problem_info"] (JSON) as LIBERO stores it, or a plain
// "language_instruction" attribute on the demo or on data/.
bool find_instruction(hid_t data, hid_t demo, std::string* out) {
  std::string s;
  for (hid_t obj : {demo, data}) {
    if (read_string_attr(obj, "problem_info", &s)) {
      auto j = nlohmann::json::parse(s, nullptr, false);
      if (j.is_object() && j.contains("language_instruction") &&
          j["language_instruction"].is_string()) {
        *out = j["language_instruction"].get<std::string>();
        return true;
      }
    }
    if (read_string_attr(obj, "language_instruction", out)) return true;
  }
  return false;
}

// "control_freq" on the demo or data/, else env_args["env_kwargs"]["control_freq"] (robomimic
// and LIBERO store the environment's constructor arguments as JSON there).
bool find_control_freq(hid_t data, hid_t demo, double* out) {
  for (hid_t obj : {demo, data})
    if (read_number_attr(obj, "control_freq", out)) return true;
  std::string s;
  if (read_string_attr(data, "env_args", &s)) {
    auto j = nlohmann::json::parse(s, nullptr, false);
    if (j.is_object() && j.contains("env_kwargs") && j["env_kwargs"].is_object()) {
      const auto& k = j["env_kwargs"];
      if (k.contains("control_freq") && k["control_freq"].is_number()) {
        *out = k["control_freq"].get<double>();
        return true;
      }
    }
  }
  return false;
}

std::vector<hsize_t> dataset_dims(hid_t ds) {
  Handle space(H5Dget_space(ds), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(rank > 0 ? rank : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return dims;
}

std::string dims_string(const std::vector<hsize_t>& d) {
  std::string s = "(";
  for (size_t i = 0; i < d.size(); ++i) s += (i ? ", " : "") + std::to_string(d[i]);
  return s + ")";
}

// Reads a numeric (T, n) or (T,) dataset as float; returns n (1 for rank 1).
int read_float_matrix(hid_t demo, const std::string& key, const std::string& where,
                      std::vector<float>* out, int* rows) {
  if (!link_exists(demo, key)) fail(where, "missing dataset '" + key + "'");
  Handle ds(H5Dopen2(demo, key.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) fail(where, "cannot open dataset '" + key + "'");
  Handle type(H5Dget_type(ds.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_FLOAT && cls != H5T_INTEGER) fail(where, "dataset '" + key + "' is not numeric");
  const auto dims = dataset_dims(ds.get());
  if (dims.empty() || dims.size() > 2)
    fail(where, "dataset '" + key + "' has shape " + dims_string(dims) + ", expected (T, n)");
  // A shape is only a header: a small (or corrupt) file can declare billions of values, so the
  // shape is bounded before anything is allocated for it.
  constexpr uint64_t kMaxSteps = 1000000, kMaxColumns = 4096;
  const uint64_t cols64 = dims.size() == 2 ? dims[1] : 1;
  if (dims[0] > kMaxSteps || cols64 > kMaxColumns)
    fail(where, "dataset '" + key + "' has shape " + dims_string(dims) + ", more than " +
                    std::to_string(kMaxSteps) + " steps of " + std::to_string(kMaxColumns) +
                    " values a demonstration may have");
  *rows = static_cast<int>(dims[0]);
  const int cols = static_cast<int>(cols64);
  out->resize(static_cast<size_t>(*rows) * cols);
  if (!out->empty() &&
      H5Dread(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, out->data()) < 0)
    fail(where, "cannot read dataset '" + key + "' (truncated or corrupt file?)");
  return cols;
}

void check_finite(const std::vector<float>& v, int cols, const std::string& key,
                  const std::string& where) {
  for (size_t i = 0; i < v.size(); ++i)
    if (!std::isfinite(v[i]))
      fail(where, "dataset '" + key + "' has a non-finite value at step " +
                      std::to_string(i / cols) + ", column " + std::to_string(i % cols));
}

void read_images(hid_t demo, const std::string& path, const std::string& where, int expect_t,
                 const models::ModelConfig* cfg, Demo* d) {
  if (!link_exists(demo, path)) fail(where, "missing dataset '" + path + "'");
  Handle ds(H5Dopen2(demo, path.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) fail(where, "cannot open dataset '" + path + "'");
  Handle type(H5Dget_type(ds.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_INTEGER || H5Tget_size(type.get()) != 1)
    fail(where, "dataset '" + path + "' must be uint8 images");
  const auto dims = dataset_dims(ds.get());
  if (dims.size() != 4 || dims[3] != 3 || dims[1] != dims[2])
    fail(where,
         "dataset '" + path + "' has shape " + dims_string(dims) + ", expected (T, S, S, 3) RGB");
  // Bounded before allocating, like the float datasets: 1024 px is far beyond any policy input.
  if (dims[0] != static_cast<hsize_t>(expect_t) || dims[1] > 1024)
    fail(where, "dataset '" + path + "' has shape " + dims_string(dims) + ": " +
                    std::to_string(expect_t) + " frames of at most 1024 px expected");
  const int t = static_cast<int>(dims[0]);
  const int s = static_cast<int>(dims[1]);
  if (t != expect_t)
    fail(where, "dataset '" + path + "' has " + std::to_string(t) + " frames but actions has " +
                    std::to_string(expect_t) + " steps");
  if (cfg && s != cfg->image_size)
    fail(where, "dataset '" + path + "' has " + std::to_string(s) + "x" + std::to_string(s) +
                    " images but the config's image_size is " + std::to_string(cfg->image_size));
  if (d->image_size != 0 && d->image_size != s) fail(where, "cameras have different image sizes");
  d->image_size = s;
  std::vector<uint8_t> pix(static_cast<size_t>(t) * s * s * 3);
  if (!pix.empty() &&
      H5Dread(ds.get(), H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, pix.data()) < 0)
    fail(where, "cannot read dataset '" + path + "' (truncated or corrupt file?)");
  d->views.push_back(std::move(pix));
}

int demo_number(const std::string& name) {
  if (name.rfind("demo_", 0) != 0 || name.size() == 5) return -1;
  int n = 0;
  for (size_t i = 5; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return -1;
    // More digits than an int holds is not a demo index (found by fuzz_hdf5_demos:
    // tests/fuzz/regressions/fuzz_hdf5_demos/demo_number_overflow).
    if (n > (std::numeric_limits<int>::max() - 9) / 10) return -1;
    n = n * 10 + (name[i] - '0');
  }
  return n;
}

// Where a layout keeps a demo's datasets, relative to the demo's group, and the keys in use.
struct LayoutKeys {
  DataLayout layout;
  std::string actions, obs, images;  // the actions dataset; the prefixes of proprio and images
  std::vector<std::string> views, proprio;
  double default_freq;
};

LayoutKeys layout_keys(DataLayout layout, const DataOptions& opts) {
  LayoutKeys k;
  k.layout = layout;
  const bool aloha = layout == DataLayout::kAloha;
  k.actions = aloha ? "action" : "actions";
  k.obs = aloha ? "observations/" : "obs/";
  k.images = aloha ? "observations/images/" : "obs/";
  k.views = opts.view_keys.empty() ? default_view_keys(layout) : opts.view_keys;
  k.proprio = opts.proprio_keys.empty() ? default_proprio_keys(layout) : opts.proprio_keys;
  k.default_freq = opts.default_control_freq > 0 ? opts.default_control_freq
                   : aloha                       ? kAlohaControlFreq
                                                 : kDefaultControlFreq;
  return k;
}

// A demo's proprio: the listed keys side by side, one row per step.
void read_proprio(hid_t demo, const LayoutKeys& k, const std::string& where, int t,
                  const models::ModelConfig* cfg, Demo* d) {
  std::vector<std::vector<float>> parts;
  std::vector<int> widths;
  for (const auto& key : k.proprio) {
    std::vector<float> v;
    int rows = 0;
    const std::string path = k.obs + key;
    const int w = read_float_matrix(demo, path, where, &v, &rows);
    if (rows != t)
      fail(where, "dataset '" + path + "' has " + std::to_string(rows) + " steps but " + k.actions +
                      " has " + std::to_string(t));
    check_finite(v, w, path, where);
    parts.push_back(std::move(v));
    widths.push_back(w);
    d->proprio_dim += w;
  }
  if (cfg && d->proprio_dim != cfg->proprio_dim)
    fail(where, "proprio (" + std::to_string(k.proprio.size()) + " keys) has " +
                    std::to_string(d->proprio_dim) + " values but the config's proprio_dim is " +
                    std::to_string(cfg->proprio_dim));
  d->proprio.resize(static_cast<size_t>(t) * d->proprio_dim);
  for (int s = 0; s < t; ++s) {
    int off = 0;
    for (size_t p = 0; p < parts.size(); ++p) {
      std::copy_n(parts[p].data() + static_cast<size_t>(s) * widths[p], widths[p],
                  d->proprio.data() + static_cast<size_t>(s) * d->proprio_dim + off);
      off += widths[p];
    }
  }
}

// One demo: `demo` is its group (LIBERO's data/demo_<i>, ALOHA's file root); `data` holds the
// attributes shared by a file's demos (LIBERO's data/, ALOHA's root again).
Demo read_one(hid_t data, hid_t demo, const std::string& file, const std::string& name, int index,
              const LayoutKeys& k, const DataOptions& opts, const models::ModelConfig* cfg) {
  Demo d;
  d.file = file;
  d.layout = k.layout;
  d.file_stem = fs::path(file).stem().string();
  d.name = name;
  d.index = index;
  const std::string where = d.where();

  if (!find_instruction(data, demo, &d.instruction))
    fail(where, k.layout == DataLayout::kAloha
                    ? "no language instruction (expected a language_instruction attribute on "
                      "the file's root)"
                    : "no language instruction (expected data/ attribute problem_info with "
                      "\"language_instruction\", or a language_instruction attribute)");
  d.control_freq = k.default_freq;
  double f = 0;
  if (find_control_freq(data, demo, &f)) d.control_freq = f;
  if (opts.control_freq_override > 0) d.control_freq = opts.control_freq_override;
  if (!(d.control_freq > 0)) fail(where, "control frequency must be positive");

  int t = 0;
  d.action_dim = read_float_matrix(demo, k.actions, where, &d.actions, &t);
  if (t < 1) fail(where, "dataset '" + k.actions + "' is empty");
  d.length = t;
  check_finite(d.actions, d.action_dim, k.actions, where);
  if (cfg && d.action_dim != cfg->action_dim)
    fail(where, k.actions + " have " + std::to_string(d.action_dim) +
                    " dimensions but the config's action_dim is " +
                    std::to_string(cfg->action_dim));
  if (link_exists(demo, "dones")) {
    std::vector<float> dones;
    int n = 0;
    read_float_matrix(demo, "dones", where, &dones, &n);
    if (n != t)
      fail(where, "dataset 'dones' has " + std::to_string(n) + " steps but actions has " +
                      std::to_string(t));
  }
  read_proprio(demo, k, where, t, cfg, &d);
  if (cfg && static_cast<int>(k.views.size()) != cfg->n_views)
    fail(where, std::to_string(k.views.size()) + " camera keys given but the config has " +
                    std::to_string(cfg->n_views) + " views");
  for (const auto& key : k.views) read_images(demo, k.images + key, where, t, cfg, &d);
  return d;
}

// ALOHA's episode_<i>.hdf5: i, or 0 for another name.
int episode_number(const std::string& stem) {
  const std::string prefix = "episode_";
  if (stem.rfind(prefix, 0) != 0) return 0;
  const int n = demo_number("demo_" + stem.substr(prefix.size()));
  return n < 0 ? 0 : n;
}

// ALOHA keeps one folder of episode files per task: the folder's name is the task, as LIBERO's
// file stem is.
std::string aloha_task_of(const std::string& path) {
  const std::string dir = fs::path(path).parent_path().filename().string();
  return dir.empty() ? std::string(".") : dir;
}

// LIBERO's data/demo_<i> groups, in numeric order.
std::vector<std::pair<int, std::string>> libero_demo_names(hid_t data, const std::string& path) {
  H5G_info_t info;
  if (H5Gget_info(data, &info) < 0) fail(path, "cannot list group 'data'");
  std::vector<std::pair<int, std::string>> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    char buf[256];
    const ssize_t n =
        H5Lget_name_by_idx(data, ".", H5_INDEX_NAME, H5_ITER_INC, i, buf, sizeof(buf), H5P_DEFAULT);
    if (n < 0) fail(path, "cannot list group 'data' (truncated or corrupt file?)");
    const int num = demo_number(buf);
    if (num >= 0) names.emplace_back(num, buf);
  }
  if (names.empty()) fail(path, "group 'data' has no demo_<i> groups");
  std::sort(names.begin(), names.end());
  return names;
}

}  // namespace

const char* to_string(DataLayout layout) {
  return layout == DataLayout::kAloha ? "aloha" : "libero";
}

std::vector<std::string> default_view_keys(DataLayout layout) {
  if (layout == DataLayout::kAloha)
    return {"cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"};
  return {"agentview_rgb", "eye_in_hand_rgb"};
}

std::vector<std::string> default_proprio_keys(DataLayout layout) {
  if (layout == DataLayout::kAloha) return {"qpos"};
  return {"joint_states", "gripper_states"};
}

std::vector<std::string> expand_data_paths(const std::vector<std::string>& args) {
  std::vector<std::string> files;
  for (const auto& a : args) {
    std::error_code ec;
    if (fs::is_directory(a, ec)) {
      std::vector<std::string> found;
      auto add_files = [&](const fs::path& dir) {
        for (const auto& e : fs::directory_iterator(dir)) {
          const auto ext = e.path().extension().string();
          if (e.is_regular_file() && (ext == ".hdf5" || ext == ".h5"))
            found.push_back(e.path().string());
        }
      };
      add_files(a);
      // ALOHA's datasets: one folder of episode files per task.
      for (const auto& e : fs::directory_iterator(a))
        if (e.is_directory()) add_files(e.path());
      if (found.empty()) throw DataError(a + ": no *.hdf5 or *.h5 files in this directory");
      std::sort(found.begin(), found.end());
      files.insert(files.end(), found.begin(), found.end());
    } else if (fs::exists(a, ec)) {
      files.push_back(a);
    } else {
      throw DataError(a + ": no such file or directory");
    }
  }
  if (files.empty()) throw DataError("no demonstration files given");
  return files;
}

std::vector<Demo> read_demo_file(const std::string& path, const DataOptions& opts,
                                 const models::ModelConfig* cfg,
                                 std::vector<std::string>* skipped) {
  if (opts.skip_bad_demos && !skipped)
    throw std::invalid_argument("read_demo_file: skip_bad_demos needs a list for the skipped");
  // The library's own error printer would spam stderr for every probe; our messages suffice.
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  if (H5Fis_hdf5(path.c_str()) <= 0) fail(path, "not an HDF5 file (or truncated)");
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) fail(path, "cannot open the HDF5 file (truncated or corrupt?)");
  if (!link_exists(file.get(), "data")) {
    if (!link_exists(file.get(), "observations") || !link_exists(file.get(), "action"))
      fail(path, "neither LIBERO's layout (group 'data') nor ALOHA's (/observations and /action)");
    // One ALOHA episode; a bad one is skipped like a bad LIBERO demo.
    const LayoutKeys k = layout_keys(DataLayout::kAloha, opts);
    try {
      const std::string stem = fs::path(path).stem().string();
      Demo d = read_one(file.get(), file.get(), path, stem, episode_number(stem), k, opts, cfg);
      d.file_stem = aloha_task_of(path);
      return {std::move(d)};
    } catch (const DataError& e) {
      if (!opts.skip_bad_demos) throw;
      skipped->push_back(e.what());
      fail(path, "no readable demo (1 skipped)");
    }
  }
  Handle data(H5Gopen2(file.get(), "data", H5P_DEFAULT), H5Gclose);
  if (!data.ok()) fail(path, "cannot open group 'data'");
  const auto names = libero_demo_names(data.get(), path);
  const LayoutKeys k = layout_keys(DataLayout::kLibero, opts);
  std::vector<Demo> demos;
  for (const auto& [num, name] : names) {
    try {
      Handle demo(H5Gopen2(data.get(), name.c_str(), H5P_DEFAULT), H5Gclose);
      if (!demo.ok()) fail(path + ":" + name, "cannot open the demo group");
      demos.push_back(read_one(data.get(), demo.get(), path, name, num, k, opts, cfg));
    } catch (const DataError& e) {
      if (!opts.skip_bad_demos) throw;
      skipped->push_back(e.what());
    }
  }
  if (demos.empty()) fail(path, "no readable demo (" + std::to_string(names.size()) + " skipped)");
  return demos;
}

std::vector<Demo> read_demos(const std::vector<std::string>& files, const DataOptions& opts,
                             const models::ModelConfig* cfg, std::vector<std::string>* skipped) {
  std::vector<Demo> all;
  for (const auto& f : files) {
    std::vector<Demo> demos;
    try {
      demos = read_demo_file(f, opts, cfg, skipped);
    } catch (const DataError& e) {
      if (!opts.skip_bad_demos) throw;
      skipped->push_back(e.what());
    }
    for (auto& d : demos) all.push_back(std::move(d));
  }
  return all;
}

}  // namespace smodp::trainer
