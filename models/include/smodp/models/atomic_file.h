// Replacing a file so that a kill, a crash or a full disk at any moment leaves either the old
// file or the complete new one, never a truncated file that a later run would load
// (docs/reliability.md, "Faults that lose nothing"). Every writer of a file another command
// reads back (checkpoints, models, demonstrations, annotations, tables) goes through here.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>

namespace smodp::models {

// The target path and the OS's reason ("No space left on device", "File too large").
class FileWriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A file written under temp_path() (`<path>.tmp`, in the target's directory, so the rename
// cannot cross file systems) and moved over `path` by commit(): synced first, so the rename
// never exposes blocks still in the page cache, and the directory synced after. Destroyed
// without commit() (an exception, a failed write) it removes the temporary file. A kill leaves
// at most a stale `<path>.tmp`, which the next write of the same path replaces.
class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return temp_; }
  // The writer must have closed temp_path(). Throws FileWriteError.
  void commit();

 private:
  std::string path_, temp_;
  bool committed_ = false;
};

// The whole of `data` as `path`, through an AtomicFile. Throws FileWriteError.
void write_file_atomic(const std::string& path, const void* data, size_t n);
inline void write_file_atomic(const std::string& path, const std::string& text) {
  write_file_atomic(path, text.data(), text.size());
}

}  // namespace smodp::models
