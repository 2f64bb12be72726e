// The annotator's view of LIBERO-layout HDF5 demonstrations: metadata of every demo and, on
// demand, every step-th frame of one camera. It reads the same attributes as the trainer's
// reader (trainer/src/data/hdf5_demos.cc) but never loads whole demos: a strided hyperslab
// brings in only the frames the model sees.
#include <hdf5.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>

#include "smodp/annotate/annotate.h"

namespace smodp::annotate {
namespace {

namespace fs = std::filesystem;

// Debian's HDF5 is the serial build: one thread in the library at a time.
std::mutex& hdf5_mutex() {
  static std::mutex m;
  return m;
}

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
  throw AnnotateError(where + ": " + what);
}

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
  std::string buf(H5Tget_size(type.get()), '\0');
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

bool find_instruction(hid_t data, hid_t demo, std::string* out) {
  std::string s;
  for (hid_t obj : {demo, data}) {
    if (read_string_attr(obj, "problem_info", &s)) {
      const auto j = nlohmann::json::parse(s, nullptr, false);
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

bool find_control_freq(hid_t data, hid_t demo, double* out) {
  for (hid_t obj : {demo, data})
    if (read_number_attr(obj, "control_freq", out)) return true;
  std::string s;
  if (read_string_attr(data, "env_args", &s)) {
    const auto j = nlohmann::json::parse(s, nullptr, false);
    if (j.is_object() && j.contains("env_kwargs") && j["env_kwargs"].is_object() &&
        j["env_kwargs"].contains("control_freq") && j["env_kwargs"]["control_freq"].is_number()) {
      *out = j["env_kwargs"]["control_freq"].get<double>();
      return true;
    }
  }
  return false;
}

// Object and fixture instance names of a BDDL problem (LIBERO stores the file's text in
// data.attrs["bddl_file_content"]): "(:objects\n  plate_1 bowl_2 - plate\n)" gives
// "plate 1", "bowl 2". Underscores become spaces so the model can name them in prose.
std::vector<std::string> bddl_objects(const std::string& bddl) {
  std::vector<std::string> out;
  for (const char* section : {"(:objects", "(:fixtures"}) {
    const size_t at = bddl.find(section);
    if (at == std::string::npos) continue;
    const size_t end = bddl.find(')', at);
    const std::string body =
        bddl.substr(at + std::strlen(section), end - at - std::strlen(section));
    size_t line_start = 0;
    while (line_start < body.size()) {
      size_t line_end = body.find('\n', line_start);
      if (line_end == std::string::npos) line_end = body.size();
      std::string line = body.substr(line_start, line_end - line_start);
      line_start = line_end + 1;
      const size_t dash = line.find(" - ");
      if (dash == std::string::npos) continue;
      line = line.substr(0, dash);
      size_t p = 0;
      while (p < line.size()) {
        while (p < line.size() && std::isspace(static_cast<unsigned char>(line[p]))) ++p;
        size_t q = p;
        while (q < line.size() && !std::isspace(static_cast<unsigned char>(line[q]))) ++q;
        if (q > p) {
          std::string name = line.substr(p, q - p);
          std::replace(name.begin(), name.end(), '_', ' ');
          if (std::find(out.begin(), out.end(), name) == out.end()) out.push_back(name);
        }
        p = q;
      }
    }
  }
  return out;
}

std::vector<hsize_t> dims_of(hid_t ds) {
  Handle space(H5Dget_space(ds), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(rank > 0 ? rank : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return dims;
}

herr_t collect_demo(hid_t, const char* name, const H5L_info_t*, void* op) {
  auto* names = static_cast<std::vector<std::pair<int, std::string>>*>(op);
  const std::string n = name;
  if (n.rfind("demo_", 0) == 0 && n.size() > 5 &&
      n.find_first_not_of("0123456789", 5) == std::string::npos)
    names->push_back({std::stoi(n.substr(5)), n});
  return 0;
}

// Checks the camera dataset `d->images` under `loc` and records its frame count and size.
void check_images(hid_t loc, const std::string& where, DemoInfo* d) {
  const std::string& cam = d->images;
  if (H5Lexists(loc, cam.substr(0, cam.find('/')).c_str(), H5P_DEFAULT) <= 0 ||
      H5Lexists(loc, cam.c_str(), H5P_DEFAULT) <= 0)
    fail(where, "no " + cam + " images");
  Handle ds(H5Dopen2(loc, cam.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) fail(where, cam + " is not a dataset");
  const auto dims = dims_of(ds.get());
  if (dims.size() != 4 || dims[3] != 3 || dims[1] != dims[2] || dims[0] == 0)
    fail(where, cam + " must be (T, S, S, 3) RGB images");
  Handle type(H5Dget_type(ds.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_INTEGER || H5Tget_size(type.get()) != 1)
    fail(where, cam + " must hold uint8 pixels");
  d->length = static_cast<int>(dims[0]);
  d->image_size = static_cast<int>(dims[1]);
}

// Instruction and control frequency from `data` (shared attributes) and `demo`.
void read_attributes(hid_t data, hid_t demo, const std::string& where, const std::string& stem,
                     double layout_freq, const DemoReadOptions& opts, DemoInfo* d) {
  if (!find_instruction(data, demo, &d->instruction)) d->instruction.clear();
  d->task = d->instruction.empty() ? stem : d->instruction;
  d->control_freq = opts.default_control_freq > 0 ? opts.default_control_freq : layout_freq;
  double f = 0;
  if (find_control_freq(data, demo, &f)) d->control_freq = f;
  if (opts.control_freq_override > 0) d->control_freq = opts.control_freq_override;
  if (!(d->control_freq > 0)) fail(where, "control frequency must be positive");
}

// One ALOHA episode: named after its file, its task after its folder (one per task), so its
// key is "<folder>/episode_<i>".
DemoInfo aloha_episode(hid_t file, const std::string& path, const DemoReadOptions& opts) {
  DemoInfo d;
  d.file = path;
  d.name = fs::path(path).stem().string();
  std::string stem = fs::path(path).parent_path().filename().string();
  if (stem.empty()) stem = ".";
  d.key = stem + "/" + d.name;
  d.images = "observations/images/" + (opts.camera.empty() ? "cam_high" : opts.camera);
  const std::string where = path + ":" + d.name;
  check_images(file, where, &d);
  read_attributes(file, file, where, stem, 50.0, opts, &d);
  return d;
}

std::vector<DemoInfo> list_file(const std::string& path, const DemoReadOptions& opts) {
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) fail(path, "cannot open as an HDF5 file");
  if (H5Lexists(file.get(), "data", H5P_DEFAULT) <= 0) {
    if (H5Lexists(file.get(), "observations", H5P_DEFAULT) > 0 &&
        H5Lexists(file.get(), "action", H5P_DEFAULT) > 0)
      return {aloha_episode(file.get(), path, opts)};
    fail(path, "neither LIBERO's layout (group data/) nor ALOHA's (/observations and /action)");
  }
  Handle data(H5Gopen2(file.get(), "data", H5P_DEFAULT), H5Gclose);
  if (!data.ok()) fail(path, "data/ is not a group");
  std::vector<std::pair<int, std::string>> names;
  H5Literate(data.get(), H5_INDEX_NAME, H5_ITER_NATIVE, nullptr, collect_demo, &names);
  std::sort(names.begin(), names.end());
  if (names.empty()) fail(path, "no data/demo_<i> groups");

  std::string bddl;
  read_string_attr(data.get(), "bddl_file_content", &bddl);
  const std::vector<std::string> objects = bddl_objects(bddl);
  const std::string stem = fs::path(path).stem().string();
  std::vector<DemoInfo> out;
  for (const auto& [index, name] : names) {
    DemoInfo d;
    d.file = path;
    d.name = name;
    d.index = index;
    d.key = stem + "/" + name;
    d.objects = objects;
    const std::string where = path + ":" + name;
    Handle demo(H5Gopen2(data.get(), name.c_str(), H5P_DEFAULT), H5Gclose);
    if (!demo.ok()) fail(where, "not a group");
    d.images = "obs/" + (opts.camera.empty() ? std::string("agentview_rgb") : opts.camera);
    check_images(demo.get(), where, &d);
    d.images = "data/" + name + "/" + d.images;  // from the file's root, for read_frames
    read_attributes(data.get(), demo.get(), where, stem, 20.0, opts, &d);
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace

std::vector<std::string> expand_demo_paths(const std::vector<std::string>& args) {
  std::vector<std::string> out;
  for (const std::string& a : args) {
    std::error_code ec;
    if (fs::is_directory(a, ec)) {
      std::vector<std::string> in_dir;
      auto add_files = [&](const fs::path& dir) {
        for (const auto& e : fs::directory_iterator(dir)) {
          const std::string ext = e.path().extension().string();
          if (e.is_regular_file() && (ext == ".hdf5" || ext == ".h5"))
            in_dir.push_back(e.path().string());
        }
      };
      add_files(a);
      // ALOHA's datasets: one folder of episode files per task.
      for (const auto& e : fs::directory_iterator(a))
        if (e.is_directory()) add_files(e.path());
      std::sort(in_dir.begin(), in_dir.end());
      out.insert(out.end(), in_dir.begin(), in_dir.end());
    } else if (fs::is_regular_file(a, ec)) {
      out.push_back(a);
    } else {
      throw AnnotateError(a + ": no such file or directory");
    }
  }
  if (out.empty()) throw AnnotateError("no .hdf5/.h5 demonstration files found");
  return out;
}

std::vector<DemoInfo> list_demos(const std::vector<std::string>& files,
                                 const DemoReadOptions& opts) {
  std::vector<DemoInfo> all;
  for (const std::string& f : files) {
    auto d = list_file(f, opts);
    all.insert(all.end(), std::make_move_iterator(d.begin()), std::make_move_iterator(d.end()));
  }
  return all;
}

std::vector<std::vector<uint8_t>> read_frames(const DemoInfo& demo, const DemoReadOptions& opts,
                                              int step) {
  if (step < 1) throw AnnotateError("the downsampling step must be at least 1");
  const std::string where = demo.file + ":" + demo.name;
  std::lock_guard<std::mutex> lock(hdf5_mutex());
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Handle file(H5Fopen(demo.file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) fail(demo.file, "cannot open as an HDF5 file");
  const std::string& path = demo.images;
  Handle ds(H5Dopen2(file.get(), path.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) fail(where, "cannot open " + path);
  const auto dims = dims_of(ds.get());
  if (dims.size() != 4 || static_cast<int>(dims[0]) != demo.length ||
      static_cast<int>(dims[1]) != demo.image_size)
    fail(where, path + " changed since it was listed");
  const hsize_t n = (dims[0] + step - 1) / step;
  const hsize_t start[4] = {0, 0, 0, 0};
  const hsize_t stride[4] = {static_cast<hsize_t>(step), 1, 1, 1};
  const hsize_t count[4] = {n, dims[1], dims[2], 3};
  Handle fspace(H5Dget_space(ds.get()), H5Sclose);
  if (H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start, stride, count, nullptr) < 0)
    fail(where, "cannot select frames");
  Handle mspace(H5Screate_simple(4, count, nullptr), H5Sclose);
  const size_t frame_bytes = dims[1] * dims[2] * 3;
  std::vector<uint8_t> buf(n * frame_bytes);
  if (H5Dread(ds.get(), H5T_NATIVE_UINT8, mspace.get(), fspace.get(), H5P_DEFAULT, buf.data()) < 0)
    fail(where, "cannot read " + path + " (truncated file?)");
  std::vector<std::vector<uint8_t>> frames(n);
  for (hsize_t i = 0; i < n; ++i)
    frames[i].assign(buf.begin() + i * frame_bytes, buf.begin() + (i + 1) * frame_bytes);
  return frames;
}

}  // namespace smodp::annotate
