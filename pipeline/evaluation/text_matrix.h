#pragma once
// Small text files of whitespace-separated numbers (7-Scenes poses, DTU
// cameras and calibration matrices), read row by row with errors that name
// the file and the 1-based line.
#include <string>
#include <vector>

#include <Eigen/Core>

namespace r3 {

class TextMatrixFile {
 public:
  // Throws r3::Error when the file cannot be read.
  explicit TextMatrixFile(std::string path);
  const std::string& path() const { return path_; }
  // Skips blank lines; true when a line whose first word is `word` was found
  // (the cursor is then after it). Otherwise the cursor is left unchanged.
  bool find_word(const std::string& word);
  // The next `rows` non-blank lines, each of exactly `cols` finite numbers.
  // Throws r3::Error "path:LINE: ..." on a short or long row, a word that is
  // no number, a NaN or infinity, or the end of the file.
  Eigen::MatrixXd read_rows(int rows, int cols);
  // Line number (1-based) of the most recently read row.
  size_t line() const { return cursor_; }
  // True when only blank lines are left.
  bool at_end() const;

 private:
  std::string path_;
  std::vector<std::string> lines_;
  size_t cursor_ = 0;  // index of the next line to read
};

}  // namespace r3
