#include "pipeline/evaluation/text_matrix.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace r3 {

namespace {
bool blank(const std::string& s) { return s.find_first_not_of(" \t\r") == std::string::npos; }

std::vector<std::string> words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> w;
  for (std::string x; in >> x;) w.push_back(x);
  return w;
}
}  // namespace

TextMatrixFile::TextMatrixFile(std::string path) : path_(std::move(path)) {
  std::ifstream f(path_);
  if (!f) throw Error("cannot open " + path_);
  for (std::string l; std::getline(f, l);) lines_.push_back(l);
}

bool TextMatrixFile::find_word(const std::string& word) {
  for (size_t k = cursor_; k < lines_.size(); ++k) {
    const auto w = words(lines_[k]);
    if (!w.empty() && w[0] == word) {
      cursor_ = k + 1;
      return true;
    }
  }
  return false;
}

Eigen::MatrixXd TextMatrixFile::read_rows(int rows, int cols) {
  Eigen::MatrixXd m(rows, cols);
  for (int r = 0; r < rows; ++r) {
    while (cursor_ < lines_.size() && blank(lines_[cursor_])) ++cursor_;
    if (cursor_ >= lines_.size())
      throw Error(path_ + ":" + std::to_string(lines_.size()) + ": the file ends after " + std::to_string(r) +
                  " of " + std::to_string(rows) + " matrix rows");
    const std::string where = path_ + ":" + std::to_string(cursor_ + 1);
    const auto w = words(lines_[cursor_++]);
    if (int(w.size()) != cols)
      throw Error(where + ": expected " + std::to_string(cols) + " numbers in matrix row " + std::to_string(r + 1) +
                  ", got " + std::to_string(w.size()));
    for (int c = 0; c < cols; ++c) {
      double v = 0;
      // strtod accepts "nan"/"inf" so that they are reported as non-finite, not as words.
      char* end = nullptr;
      v = std::strtod(w[size_t(c)].c_str(), &end);
      if (end == w[size_t(c)].c_str() || *end != '\0') throw Error(where + ": '" + w[size_t(c)] + "' is not a number");
      if (!std::isfinite(v)) throw Error(where + ": value '" + w[size_t(c)] + "' is not finite");
      m(r, c) = v;
    }
  }
  return m;
}

bool TextMatrixFile::at_end() const {
  for (size_t k = cursor_; k < lines_.size(); ++k)
    if (!blank(lines_[k])) return false;
  return true;
}

}  // namespace r3
