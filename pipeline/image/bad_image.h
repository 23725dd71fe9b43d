#pragma once
// An input image that cannot be used: missing, unreadable, not an image,
// truncated, corrupt, or too large to decode. The message names the file;
// `reason()` is the part after it, for lists of skipped images.
#include <string>
#include <utility>

#include "core/error.h"

namespace r3 {

class BadImage : public Error {
 public:
  BadImage(std::string path, std::string reason)
      : Error(path + ": " + reason), path_(std::move(path)), reason_(std::move(reason)) {}
  const std::string& path() const { return path_; }
  const std::string& reason() const { return reason_; }

 private:
  std::string path_, reason_;
};

}  // namespace r3
