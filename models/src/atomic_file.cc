#include "smodp/models/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <utility>

namespace smodp::models {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what, int err) {
  throw FileWriteError(path + ": " + what + ": " + std::strerror(err));
}

std::string parent_dir(const std::string& path) {
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)), temp_(path_ + ".tmp") {}

AtomicFile::~AtomicFile() {
  if (!committed_) ::unlink(temp_.c_str());
}

void AtomicFile::commit() {
  const int fd = ::open(temp_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path_, "cannot reopen " + temp_, errno);
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    fail(path_, "cannot flush " + temp_ + " to disk", err);
  }
  ::close(fd);
  if (std::rename(temp_.c_str(), path_.c_str()) != 0)
    fail(path_, "cannot rename " + temp_ + " over it", errno);
  committed_ = true;
  // The rename itself survives a power cut only once the directory is synced; a file system
  // that cannot sync directories still has the complete file, so this is best effort.
  const int dir = ::open(parent_dir(path_).c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

void write_file_atomic(const std::string& path, const void* data, size_t n) {
  AtomicFile file(path);
  const int fd = ::open(file.temp_path().c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(path, "cannot create " + file.temp_path(), errno);
  const auto* p = static_cast<const uint8_t*>(data);
  size_t left = n;
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      ::close(fd);
      fail(path, "write failed", err);  // the AtomicFile removes the partial temporary file
    }
    p += w;
    left -= static_cast<size_t>(w);
  }
  if (::close(fd) != 0) fail(path, "write failed", errno);
  file.commit();
}

}  // namespace smodp::models
