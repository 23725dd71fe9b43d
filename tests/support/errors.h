#pragma once
// The message of what a call throws, for tests of error texts.
#include <exception>
#include <functional>
#include <string>

namespace r3::test {

// The what() of the exception `f` throws; "" when it throws nothing.
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace r3::test
