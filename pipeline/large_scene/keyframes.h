#pragma once
// Which images are the keyframes of a hierarchical forest (--keyframes N or
// --keyframe-list FILE). Both are checked against the loaded images before any
// network work; errors are InvalidSetting of "keyframes" or "keyframe_list".
#include <string>
#include <vector>

namespace r3 {

// N keyframes at equidistant positions of the input order: keyframe k is the
// middle image of the k-th of N equal parts, floor((2k+1) n / 2N), so one
// keyframe is the middle image and the positions are distinct for N <= n.
// Throws InvalidSetting of "keyframes" unless 1 <= N <= n.
std::vector<int> equidistant_keyframes(int count, int num_images);

// The keyframe list file: one image name a line (the file name of an input
// image, as in the scene metadata), blank lines and lines starting with '#'
// ignored, surrounding blanks trimmed. Returns the image indices in the
// file's order. Throws InvalidSetting of "keyframe_list" naming the file and
// line of an unknown, ambiguous (two inputs with that file name) or repeated
// name, an unreadable or empty file.
std::vector<int> read_keyframe_list(const std::string& file, const std::vector<std::string>& image_names);

}  // namespace r3
