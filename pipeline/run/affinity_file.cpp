#include "pipeline/run/affinity_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/error.h"

namespace r3 {
namespace {

constexpr char kMagic[8] = {'R', '3', 'A', 'F', 'F', 'I', 'N', '1'};

// Writes all of `bytes` to `fd`; false on any failure (errno set).
bool write_all(int fd, const void* data, size_t bytes) {
  const char* p = static_cast<const char*>(data);
  while (bytes > 0) {
    const ssize_t w = ::write(fd, p, bytes);
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    p += w;
    bytes -= size_t(w);
  }
  return true;
}

}  // namespace

void write_affinity_file(const std::string& path, const Eigen::MatrixXd& a) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error(tmp + ": cannot be created (" + std::strerror(errno) + ")");
  const uint64_t n = uint64_t(a.rows());
  const bool ok = a.rows() == a.cols() && write_all(fd, kMagic, sizeof kMagic) && write_all(fd, &n, sizeof n) &&
                  write_all(fd, a.data(), size_t(a.size()) * sizeof(double)) && ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!ok) {
    ::unlink(tmp.c_str());
    throw Error(tmp + ": cannot be written (" + std::string(a.rows() == a.cols() ? std::strerror(err) : "not square") +
                ")");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw Error(path + ": cannot be written (" + ec.message() + ")");
}

std::optional<Eigen::MatrixXd> read_affinity_file(const std::string& path, int64_t images) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::nullopt;
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot be opened");
  char magic[8];
  uint64_t n = 0;
  if (!f.read(magic, sizeof magic) || std::memcmp(magic, kMagic, sizeof kMagic) != 0)
    throw Error(path + ": not an affinity file");
  if (!f.read(reinterpret_cast<char*>(&n), sizeof n)) throw Error(path + ": truncated");
  if (n != uint64_t(images))
    throw Error(path + ": an affinity of " + std::to_string(n) + " images, this run has " + std::to_string(images));
  Eigen::MatrixXd a(images, images);
  if (!f.read(reinterpret_cast<char*>(a.data()), std::streamsize(size_t(a.size()) * sizeof(double))))
    throw Error(path + ": truncated");
  return a;
}

}  // namespace r3
