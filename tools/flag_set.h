#pragma once
// A subcommand's command-line flags, each declared once (name, value, default,
// help, what it sets): the parser, the usage text and the hints added to
// errors about a setting all come from that one declaration.
//
// Accepted forms: `--name value`, `--name=value`, switches (`--name`) and
// positionals (anything not starting with "--", and "--" itself). Unknown
// flags are an error naming them; every command also takes --help.
#include <algorithm>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/invalid_setting.h"

namespace r3::tools {

template <class Settings>
struct FlagSpec {
  std::string name;          // "batch" for --batch
  std::string value_name;    // shown in the usage ("N"); empty: a switch, no value
  std::string default_text;  // shown as "(default: ...)"; empty: nothing shown
  std::string help;          // one paragraph; the usage text wraps it
  // Stores a value in the settings (a switch gets ""). Errors it throws are
  // reported as "option --name: <what>".
  std::function<void(Settings&, const std::string& value)> set;
  // The library setting this flag fills (InvalidSetting::setting()), so errors
  // about that setting point at the flag; empty: none.
  std::string setting = {};
  bool required = false;
  bool repeatable = false;   // every occurrence is stored, in order; else the last one wins
  // Positionals are further values of this (repeatable) flag, after the
  // flagged ones; they count for `required`.
  bool takes_positionals = false;
  // Added to an error about `setting` as " (hint)"; empty: the error gets the
  // prefix "option --name: " instead.
  std::string hint = {};
};

// --device, declared alike by every command that opens a Vulkan device.
template <class Settings>
FlagSpec<Settings> device_flag(std::string Settings::*device) {
  return {"device", "D", "", "Vulkan device index or name (`regist3r devices` lists them)",
          [device](Settings& s, const std::string& v) { s.*device = v; }};
}

// Values of flags: the messages say what is wrong with the value; the flag
// set adds which flag it was.
inline int parse_int(const std::string& v) {
  try {
    size_t pos = 0;
    const int r = std::stoi(v, &pos);
    if (pos == v.size()) return r;
  } catch (...) {
  }
  throw Error("'" + v + "' is not an integer");
}

inline double parse_double(const std::string& v) {
  try {
    size_t pos = 0;
    const double r = std::stod(v, &pos);
    if (pos == v.size()) return r;
  } catch (...) {
  }
  throw Error("'" + v + "' is not a number");
}

// A whole number >= 0.
inline size_t parse_count(const std::string& v) {
  const int n = parse_int(v);
  if (n < 0) throw Error(v + " must be >= 0");
  return size_t(n);
}

template <class Settings>
class FlagSet {
 public:
  // `operands`: the positionals' synopsis ("IN OUT.safetensors"; may be empty);
  // `description`: paragraphs printed between the synopsis and the flags.
  FlagSet(std::string command, std::string operands, std::string description, std::vector<FlagSpec<Settings>> flags)
      : command_(std::move(command)), operands_(std::move(operands)), description_(std::move(description)),
        flags_(std::move(flags)) {}

  struct Parsed {
    bool help = false;                    // --help given: nothing was stored
    std::vector<std::string> positional;  // in order
  };

  // Reads argv; unless --help is among the flags, stores every flag given in
  // `settings` (in declaration order) and checks that the required ones are there.
  Parsed parse(const std::vector<std::string>& argv, Settings& settings) const {
    Parsed parsed;
    std::map<std::string, std::vector<std::string>> given;
    for (size_t i = 0; i < argv.size(); ++i) {
      const std::string& a = argv[i];
      if (a.rfind("--", 0) != 0 || a == "--") {
        parsed.positional.push_back(a);
        continue;
      }
      std::string name = a.substr(2), value;
      bool has_value = false;
      if (auto eq = name.find('='); eq != std::string::npos) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
        has_value = true;
      }
      const FlagSpec<Settings>* f = find(name);
      if (name == "help" || (f && f->value_name.empty())) {
        if (has_value) throw Error("option --" + name + " takes no value");
        given[name].push_back("");
      } else if (f) {
        if (!has_value) {
          if (i + 1 >= argv.size()) throw Error("option --" + name + " needs a value");
          value = argv[++i];
        }
        given[name].push_back(value);
      } else {
        throw Error("unknown option --" + name);
      }
    }
    if (given.count("help")) {
      parsed.help = true;
      return parsed;
    }
    for (const auto& f : flags_) {
      if (!f.takes_positionals) continue;
      for (auto& p : parsed.positional) given[f.name].push_back(p);
      parsed.positional.clear();
    }
    for (const auto& f : flags_) {
      auto it = given.find(f.name);
      if (it == given.end()) {
        if (f.required) throw Error("missing required option --" + f.name);
        continue;
      }
      const auto& values = it->second;
      for (size_t k = f.repeatable ? 0 : values.size() - 1; k < values.size(); ++k) {
        try {
          f.set(settings, values[k]);
        } catch (const Error& e) {
          throw Error("option --" + f.name + ": " + e.what());
        }
      }
    }
    return parsed;
  }

  // "usage: regist3r COMMAND ..." with every flag, its value, default and help.
  std::string usage() const {
    std::string out;
    // Synopsis, wrapped.
    std::vector<std::string> tokens;
    if (!operands_.empty()) tokens.push_back(operands_);
    for (const auto& f : flags_) tokens.push_back(f.required ? flag_token(f) : bracketed(flag_token(f)));
    std::string line = "usage: regist3r " + command_;
    for (const auto& t : tokens) {
      if (line.size() + 1 + t.size() > kWidth) {
        out += line + "\n";
        line = std::string(kSynopsisIndent, ' ') + t;
      } else {
        line += " " + t;
      }
    }
    out += line + "\n";
    // The description: paragraphs separated by '\n', each wrapped.
    std::istringstream paragraphs(description_);
    for (std::string p; std::getline(paragraphs, p);) out += wrap(p, 2);
    // One entry per flag: the flag and its value, then the help in a column.
    size_t column = std::string("--help").size();
    for (const auto& f : flags_) column = std::max(column, flag_token(f).size());
    column = std::min(column, kMaxFlagColumn) + 4;
    std::vector<std::pair<std::string, std::string>> entries;
    for (const auto& f : flags_) {
      std::string help = f.help;
      if (!f.default_text.empty()) help += " (default: " + f.default_text + ")";
      entries.push_back({flag_token(f), help});
    }
    entries.push_back({"--help", "this text"});
    for (const auto& [token, help] : entries) {
      std::string head = "  " + token;
      std::string body = wrap(help, column);
      if (body.empty()) {
        out += head + "\n";
      } else if (head.size() + 2 <= column) {
        out += head + body.substr(head.size());
      } else {
        out += head + "\n" + body;
      }
    }
    return out;
  }

  // The message of an error about a setting, pointing at the flag that fills it.
  std::string explain(const InvalidSetting& e) const {
    for (const auto& f : flags_) {
      if (f.setting.empty() || f.setting != e.setting()) continue;
      if (!f.hint.empty()) return std::string(e.what()) + " (" + f.hint + ")";
      return "option --" + f.name + ": " + e.what();
    }
    return e.what();
  }

  // How the command line spells `setting` ("--focal"); empty when no flag fills it.
  std::string flag_for(const std::string& setting) const {
    for (const auto& f : flags_)
      if (!f.setting.empty() && f.setting == setting) return "--" + f.name;
    return "";
  }

  // Runs a command's body; an InvalidSetting escaping it is rethrown with the
  // flag that fills the setting named.
  template <class Body>
  int run(Body body) const {
    try {
      return body();
    } catch (const InvalidSetting& e) {
      throw Error(explain(e));
    }
  }

  const std::string& command() const { return command_; }
  const std::vector<FlagSpec<Settings>>& flags() const { return flags_; }

 private:
  static constexpr size_t kWidth = 100;
  static constexpr size_t kSynopsisIndent = 9;
  static constexpr size_t kMaxFlagColumn = 22;

  const FlagSpec<Settings>* find(const std::string& name) const {
    for (const auto& f : flags_)
      if (f.name == name) return &f;
    return nullptr;
  }

  static std::string bracketed(const std::string& s) {
    std::string out = "[";
    out += s;
    out += "]";
    return out;
  }

  static std::string flag_token(const FlagSpec<Settings>& f) {
    return "--" + f.name + (f.value_name.empty() ? "" : " " + f.value_name);
  }

  // `text` word-wrapped to kWidth columns, every line indented by `indent`.
  static std::string wrap(const std::string& text, size_t indent) {
    std::istringstream words(text);
    std::string out, line, word;
    while (words >> word) {
      if (!line.empty() && indent + line.size() + 1 + word.size() > kWidth) {
        out += std::string(indent, ' ') + line + "\n";
        line.clear();
      }
      line += (line.empty() ? "" : " ") + word;
    }
    if (!line.empty()) out += std::string(indent, ' ') + line + "\n";
    return out;
  }

  std::string command_, operands_, description_;
  std::vector<FlagSpec<Settings>> flags_;
};

}  // namespace r3::tools
