#pragma once
// One exception type for every user-facing failure: the message names the file,
// key or value at fault, so the CLI can print it as a one-line reason.
#include <stdexcept>
#include <string>

namespace r3 {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// The device could not provide memory: callers that can free some (evict
// weights of other stages) catch this, and only this, to retry.
class OutOfDeviceMemory : public Error {
 public:
  using Error::Error;
};

}  // namespace r3
