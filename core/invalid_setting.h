#pragma once
// A setting with a value that cannot work. `setting` is the setting's name in
// its options struct ("batch", "weights"), so a front end can point at its own
// spelling of it (a command-line flag) while the library knows nothing of flags.
#include <string>
#include <utility>

#include "core/error.h"

namespace r3 {

class InvalidSetting : public Error {
 public:
  InvalidSetting(std::string setting, const std::string& what) : Error(what), setting_(std::move(setting)) {}
  const std::string& setting() const { return setting_; }

 private:
  std::string setting_;
};

}  // namespace r3
