// What a person reads while a reconstruction runs. Progress lines on a
// simulated clock: the plain style's rate limit (1 s and 5% between count
// lines, every stage's final line), the terminal style's redrawn line and
// final newline, notes in between, quiet. And the PnP failure notes: one per
// image when a few fail, one line with the likely cause when most do.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/progress.h"
#include "pipeline/reconstruction.h"

using namespace r3;

namespace {

// A Progress writing into memory on a clock the test moves.
struct Captured {
  char* data = nullptr;
  size_t size = 0;
  std::FILE* stream = open_memstream(&data, &size);
  double t = 0;
  ~Captured() {
    if (stream) std::fclose(stream);
    std::free(data);
  }
  ProgressOptions options(ProgressStyle style, bool quiet = false) {
    ProgressOptions o;
    o.quiet = quiet;
    o.style = style;
    o.stream = stream;
    o.width = 100;
    o.clock = [this] { return t; };
    return o;
  }
  std::string text() {
    std::fflush(stream);
    return std::string(data, size);
  }
};

std::vector<std::string> lines_of(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

// The number in a count line "[stage] 123/1000 images, ...".
size_t done_of(const std::string& line) {
  const size_t close = line.find("] ");
  return std::stoul(line.substr(close + 2));
}

}  // namespace

TEST(Progress, PlainLinesAreRateLimited) {
  Captured c;
  Progress p(c.options(ProgressStyle::Plain));
  EXPECT_FALSE(p.terminal());
  // Fast items: 1000 in 10 s, one per 10 ms.
  p.begin("encode", 1000);
  for (int i = 0; i < 1000; ++i) {
    c.t += 0.01;
    p.advance();
  }
  p.end();
  auto lines = lines_of(c.text());
  ASSERT_GE(lines.size(), 2u);
  EXPECT_EQ(lines.front(), "[encode] started (1000 images)");
  EXPECT_EQ(lines.back(), "[encode] done: 1000 images in 10.0 s (100.00 images/s)");
  const size_t counts = lines.size() - 2;
  EXPECT_GE(counts, 8u);   // about one a second
  EXPECT_LE(counts, 10u);  // never more
  size_t last = 0;
  for (size_t i = 1; i + 1 < lines.size(); ++i) {
    const size_t done = done_of(lines[i]);
    EXPECT_GE(done - last, 50u) << lines[i];  // 5% of the stage between lines
    EXPECT_NE(lines[i].find("ETA"), std::string::npos) << lines[i];
    EXPECT_NE(lines[i].find("images/s"), std::string::npos) << lines[i];
    last = done;
  }

  // Slow items: 100 over 1000 s; the 5% step is what limits the lines.
  Captured slow;
  Progress q(slow.options(ProgressStyle::Plain));
  q.begin("Regist3R", 100);
  for (int i = 0; i < 100; ++i) {
    slow.t += 10;
    q.advance();
  }
  q.end();
  lines = lines_of(slow.text());
  EXPECT_EQ(lines.size(), 2u + 19u);  // at 5, 10, ..., 95 images, then the final line
  EXPECT_EQ(lines[1], "[Regist3R] 5/100 images, 10.0 s/image, ETA 15:50");
  EXPECT_EQ(lines.back(), "[Regist3R] done: 100 images in 16:40 (10.0 s/image)");
}

TEST(Progress, PlainSingleStepsAndNotes) {
  Captured c;
  Progress p(c.options(ProgressStyle::Plain));
  p.begin("tree");
  c.t = 0.25;
  p.end();
  p.note("something to know", "focal_px");
  EXPECT_EQ(c.text(), "[tree] started\n[tree] done in 0.25 s\nwarning: something to know (setting focal_px)\n");
  EXPECT_DOUBLE_EQ(p.seconds("tree"), 0.25);
}

TEST(Progress, TerminalLineIsRedrawnAndEndsWithANewline) {
  Captured c;
  ProgressOptions o = c.options(ProgressStyle::Terminal);
  o.setting_name = [](const std::string& s) { return "--" + s; };
  Progress p(o);
  EXPECT_TRUE(p.terminal());
  p.begin("encode", 40);
  for (int i = 0; i < 40; ++i) {
    c.t += 0.05;
    p.advance();
    if (i == 19) p.note("image 20 is odd", "min_conf");
  }
  p.end();
  p.begin("tree");
  c.t += 1;
  p.end();
  const std::string out = c.text();
  // Everything before the note and between it and the end is one line, redrawn.
  const auto lines = lines_of(out);
  ASSERT_EQ(lines.size(), 3u) << out;
  EXPECT_NE(lines[0].find("warning: image 20 is odd (--min_conf)"), std::string::npos) << lines[0];
  // Redraws every 0.1 s (every other item), each starting with '\r'.
  const size_t frames = size_t(std::count(lines[1].begin(), lines[1].end(), '\r'));
  EXPECT_GE(frames, 10u);
  EXPECT_LE(frames, 12u);
  // The last frame of a stage: a full bar, the count, the rate and the time.
  const std::string last = lines[1].substr(lines[1].rfind('\r') + 1);
  EXPECT_EQ(last.substr(0, last.find_last_not_of(' ') + 1),
            "[encode] 100% [########################################] 40/40  20.00 images/s  2.0 s");
  // A frame mid-way has the ETA and a partial bar; no frame is wider than the terminal.
  std::istringstream frames_in(lines[0] + "\r" + lines[1]);
  bool saw_eta = false;
  for (std::string f; std::getline(frames_in, f, '\r');) {
    EXPECT_LT(f.size(), 100u) << f;
    saw_eta |= f.find("ETA 1.0 s") != std::string::npos && f.find(" 50% [####################....") != std::string::npos;
  }
  EXPECT_TRUE(saw_eta) << out;
  const std::string tree = lines[2].substr(lines[2].rfind('\r') + 1);
  EXPECT_EQ(tree, "[tree] done in 1.00 s");
  EXPECT_EQ(out.back(), '\n');
}

TEST(Progress, QuietPrintsOnlyNotes) {
  for (ProgressStyle style : {ProgressStyle::Plain, ProgressStyle::Terminal}) {
    Captured c;
    Progress p(c.options(style, /*quiet=*/true));
    p.begin("load", 3);
    p.advance(3);
    p.end();
    p.note("kept");
    EXPECT_EQ(c.text(), "warning: kept\n");
    EXPECT_EQ(p.times().size(), 1u);
  }
}

TEST(Progress, DurationsReadLikeAClock) {
  EXPECT_EQ(duration_text(4.24), "4.2 s");
  EXPECT_EQ(duration_text(83), "1:23");
  EXPECT_EQ(duration_text(7387), "2:03:07");
  EXPECT_EQ(duration_text(-1), "?");
}

namespace {

// A reconstruction of `n` images whose first `failed` failed PnP with `points` confident pixels.
Reconstruction with_pnp_failures(int n, int failed, int points, double focal = 200) {
  Reconstruction rec;
  rec.focal_px = focal;
  for (int i = 0; i < n; ++i) {
    PreprocessedImage im;
    im.name = "img" + std::to_string(i) + ".jpg";
    rec.images.push_back(im);
    PnpResult p;
    p.ok = i >= failed;
    p.num_points = i < failed ? points : 5000;
    if (!p.ok) p.reason = "reason " + std::to_string(i);
    rec.poses.push_back(p);
  }
  return rec;
}

}  // namespace

TEST(PnpFailureNotes, FewFailuresOneNoteEach) {
  ReconstructionOptions opt;
  EXPECT_TRUE(pnp_failure_notes(with_pnp_failures(10, 0, 0), opt).empty());
  const auto notes = pnp_failure_notes(with_pnp_failures(10, 3, 100), opt);
  ASSERT_EQ(notes.size(), 3u);
  EXPECT_EQ(notes[0].message, "PnP failed for img0.jpg: reason 0");
  EXPECT_EQ(notes[2].setting, "");
}

TEST(PnpFailureNotes, ManyFailuresOneLine) {
  ReconstructionOptions opt;
  // 4 of 10: not most, so no cause is guessed.
  auto notes = pnp_failure_notes(with_pnp_failures(10, 4, 100), opt);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0].message,
            "PnP failed for 4 of 10 images (img0.jpg, img1.jpg, img2.jpg, img3.jpg; each reason is in the scene "
            "metadata, pnp_failed); the first: reason 0");
  // Most, with too few confident pixels: the threshold.
  notes = pnp_failure_notes(with_pnp_failures(10, 8, 2), opt);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].message.find("PnP failed for 8 of 10 images (img0.jpg, img1.jpg, img2.jpg, img3.jpg, img4.jpg "
                                  "and 3 more;"),
            std::string::npos)
      << notes[0].message;
  EXPECT_NE(notes[0].message.find("likely cause: the confidence threshold min_conf 6 leaves fewer than 4 pixels "
                                  "above it in 8 of them (median 2)"),
            std::string::npos)
      << notes[0].message;
  EXPECT_EQ(notes[0].setting, "min_conf");
  // All, with a focal that came out as NaN or 0: the focal, whatever else.
  for (double focal : {std::nan(""), 0.0}) {
    notes = pnp_failure_notes(with_pnp_failures(3, 3, 0, focal), opt);
    ASSERT_EQ(notes.size(), 1u);
    EXPECT_EQ(notes[0].message.rfind("PnP failed for all 3 images", 0), 0u) << notes[0].message;
    EXPECT_NE(notes[0].message.find("likely cause: the focal length estimated from the root pointmap is " +
                                    std::string(std::isnan(focal) ? "nan" : "0") + " px"),
              std::string::npos)
        << notes[0].message;
    EXPECT_EQ(notes[0].setting, "focal_px");
  }
  // Most, with enough points: no guess beyond the first reason.
  notes = pnp_failure_notes(with_pnp_failures(4, 3, 900), opt);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_NE(notes[0].message.find("; the first: reason 0"), std::string::npos) << notes[0].message;
  EXPECT_EQ(notes[0].setting, "");
}
