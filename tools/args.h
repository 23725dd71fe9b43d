#pragma once
// Minimal option parser for subcommands: `--name value`, `--name=value`,
// boolean flags and positionals. Unknown options are an error naming them.
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/error.h"

namespace r3::tools {

class Args {
 public:
  // `flags`: options without a value; `options`: options taking one value
  // (a repeated option keeps every value, see all()).
  Args(const std::vector<std::string>& argv, std::set<std::string> flags, std::set<std::string> options) {
    for (size_t i = 0; i < argv.size(); ++i) {
      const std::string& a = argv[i];
      if (a.rfind("--", 0) != 0 || a == "--") {
        positional_.push_back(a);
        continue;
      }
      std::string name = a.substr(2), value;
      bool has_value = false;
      if (auto eq = name.find('='); eq != std::string::npos) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
        has_value = true;
      }
      if (flags.count(name)) {
        if (has_value) throw Error("option --" + name + " takes no value");
        values_[name].push_back("1");
      } else if (options.count(name)) {
        if (!has_value) {
          if (i + 1 >= argv.size()) throw Error("option --" + name + " needs a value");
          value = argv[++i];
        }
        values_[name].push_back(value);
      } else {
        throw Error("unknown option --" + name);
      }
    }
  }
  bool flag(const std::string& n) const { return values_.count(n) != 0; }
  std::optional<std::string> get(const std::string& n) const {
    auto it = values_.find(n);
    if (it == values_.end()) return std::nullopt;
    return it->second.back();
  }
  std::string get_or(const std::string& n, const std::string& def) const { return get(n).value_or(def); }
  std::string required(const std::string& n) const {
    auto v = get(n);
    if (!v) throw Error("missing required option --" + n);
    return *v;
  }
  std::vector<std::string> all(const std::string& n) const {
    auto it = values_.find(n);
    return it == values_.end() ? std::vector<std::string>{} : it->second;
  }
  int get_int(const std::string& n, int def) const {
    auto v = get(n);
    if (!v) return def;
    try {
      size_t pos = 0;
      int r = std::stoi(*v, &pos);
      if (pos != v->size()) throw 0;
      return r;
    } catch (...) {
      throw Error("option --" + n + ": '" + *v + "' is not an integer");
    }
  }
  double get_double(const std::string& n, double def) const {
    auto v = get(n);
    if (!v) return def;
    try {
      size_t pos = 0;
      double r = std::stod(*v, &pos);
      if (pos != v->size()) throw 0;
      return r;
    } catch (...) {
      throw Error("option --" + n + ": '" + *v + "' is not a number");
    }
  }
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::vector<std::string>> values_;
  std::vector<std::string> positional_;
};

}  // namespace r3::tools
