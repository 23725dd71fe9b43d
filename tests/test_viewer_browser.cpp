// viewer.html in a real browser: Debian's chromium, headless, driven by
// chromedriver (WebDriver over HTTP on localhost) opens the viewer of a
// reconstruction of the golden tiny case from disk (file://, no server); the
// page must log no errors, its screenshot must show points (not a blank
// canvas), and a click on a camera must show that camera's details and image.
// Without chromium or chromedriver the test skips with a message, and fails
// under CI=true (scripts/setup.sh installs both).
//
// WebGL without a GPU: chromium's software path (SwiftShader through ANGLE),
// which recent chromium enables only when asked (--enable-unsafe-swiftshader).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "tests/support/golden.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

const char* kChromium = "/usr/bin/chromium";
const char* kChromedriver = "/usr/bin/chromedriver";

std::string q(const std::string& s) { return "'" + s + "'"; }

// One HTTP/1.1 request to 127.0.0.1:port ("Connection: close"); returns the body.
std::string http(int port, const std::string& method, const std::string& path, const std::string& body = "") {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw r3::Error("socket failed");
  timeval timeout{120, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(uint16_t(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    throw r3::Error("cannot connect to chromedriver on port " + std::to_string(port));
  }
  const std::string request = method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                              "\r\nConnection: close\r\nContent-Type: application/json; charset=utf-8\r\n"
                              "Content-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
  for (size_t sent = 0; sent < request.size();) {
    const ssize_t n = ::send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) {
      ::close(fd);
      throw r3::Error("send to chromedriver failed");
    }
    sent += size_t(n);
  }
  // Read the head, then the body to its Content-Length (chromedriver keeps the
  // connection open whatever the request asks), or to the end of the stream.
  std::string response, head;
  size_t head_end = std::string::npos, content_length = std::string::npos;
  char buf[65536];
  for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) {
    response.append(buf, size_t(n));
    if (head_end == std::string::npos && (head_end = response.find("\r\n\r\n")) != std::string::npos) {
      head = response.substr(0, head_end);
      for (auto& c : head) c = char(std::tolower(static_cast<unsigned char>(c)));
      if (const size_t at = head.find("content-length:"); at != std::string::npos)
        content_length = std::stoul(head.substr(at + 15));
    }
    if (content_length != std::string::npos && response.size() >= head_end + 4 + content_length) break;
  }
  ::close(fd);
  if (head_end == std::string::npos) throw r3::Error("no HTTP response from chromedriver for " + path);
  std::string content = response.substr(head_end + 4);
  if (head.find("transfer-encoding: chunked") != std::string::npos) {
    std::string decoded;
    for (size_t pos = 0;;) {
      const size_t line_end = content.find("\r\n", pos);
      if (line_end == std::string::npos) break;
      const size_t size = std::stoul(content.substr(pos, line_end - pos), nullptr, 16);
      if (size == 0) break;
      decoded += content.substr(line_end + 2, size);
      pos = line_end + 2 + size + 2;
    }
    content = decoded;
  }
  return content;
}

// A chromedriver process and one headless chromium session in it.
class Browser {
 public:
  Browser() {
    // A free port: bound, read back and released (chromedriver binds it next).
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof addr;
    ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
    ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    ::close(fd);
    log_ = fs::temp_directory_path() / ("r3_chromedriver_" + std::to_string(::getpid()) + ".log");
    driver_ = ::fork();
    if (driver_ == 0) {
      const std::string port_arg = "--port=" + std::to_string(port_), log_arg = "--log-path=" + log_.string();
      ::execl(kChromedriver, kChromedriver, port_arg.c_str(), log_arg.c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    for (int i = 0; i < 200; ++i) {
      try {
        if (json::parse(http(port_, "GET", "/status")).at("value").at("ready").get<bool>()) break;
      } catch (const std::exception&) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    const json caps = {
        {"capabilities",
         {{"alwaysMatch",
           {{"browserName", "chrome"},
            {"goog:loggingPrefs", {{"browser", "ALL"}}},
            {"goog:chromeOptions",
             {{"binary", kChromium},
              {"args",
               {"--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--window-size=1024,768", "--no-first-run",
                "--user-data-dir=" + (fs::temp_directory_path() / ("r3_chromium_" + std::to_string(::getpid())))
                                         .string()}}}}}}}}};
    const json r = json::parse(http(port_, "POST", "/session", caps.dump()));
    if (!r.at("value").contains("sessionId"))
      throw r3::Error("chromedriver did not start chromium: " + r.dump() + "\n" + driver_log());
    session_ = "/session/" + r.at("value").at("sessionId").get<std::string>();
  }
  ~Browser() {
    try {
      if (!session_.empty()) http(port_, "DELETE", session_);
    } catch (const std::exception&) {
    }
    if (driver_ > 0) {
      ::kill(driver_, SIGTERM);
      ::waitpid(driver_, nullptr, 0);
    }
    std::error_code ec;
    fs::remove(log_, ec);
    fs::remove_all(fs::temp_directory_path() / ("r3_chromium_" + std::to_string(::getpid())), ec);
  }

  // A WebDriver command; returns "value", throws on a WebDriver error.
  json command(const std::string& method, const std::string& path, const json& body = json::object()) {
    const json r = json::parse(http(port_, method, session_ + path, method == "GET" ? "" : body.dump()));
    if (r.at("value").is_object() && r.at("value").contains("error"))
      throw r3::Error(path + ": " + r.at("value").dump());
    return r.at("value");
  }
  json execute(const std::string& script) {
    return command("POST", "/execute/sync", {{"script", script}, {"args", json::array()}});
  }
  std::string driver_log() const {
    std::ifstream in(log_);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  }

 private:
  int port_ = 0;
  pid_t driver_ = -1;
  std::string session_;
  fs::path log_;
};

TEST(ViewerBrowser, ShowsPointsAndCameraDetailsWithoutErrors) {
  if (!fs::exists(kChromium) || !fs::exists(kChromedriver)) {
    const std::string what = std::string(kChromium) + " or " + kChromedriver +
                             " missing (Debian packages chromium, chromium-driver; scripts/setup.sh installs them)";
    if (r3::test::in_ci()) FAIL() << what;
    GTEST_SKIP() << what;
  }
  R3_REQUIRE_GOLDEN(images, "pipeline_tiny");
  R3_REQUIRE_GOLDEN(dust3r, "dust3r_tiny/model.pth");
  R3_REQUIRE_GOLDEN(regist3r, "regist3r_tiny/model.pth");
  const fs::path tmp = fs::temp_directory_path() / ("r3_viewer_" + std::to_string(::getpid()));
  fs::remove_all(tmp);
  fs::create_directories(tmp);
  const fs::path out = tmp / "scene";
  // --focal and --min-conf 0: the tiny random networks' focal estimate is near 0
  // and their confidences low (test_export_cli says more); this registers every
  // camera and exports every pixel.
  std::string cmd = r3::test::regist3r_command() +
                    " reconstruct --quiet --size 224 --focal 224 --min-conf 0 --export viewer --dust3r " +
                    q(dust3r) + " --regist3r " + q(regist3r) + " --output " + q(out.string()) + " --images";
  for (const char* name : {"left01.jpg", "left02.jpg", "left03.jpg"})
    cmd += " " + q(images + "/" + name);
  ASSERT_EQ(std::system((cmd + " > " + q((tmp / "run.log").string()) + " 2>&1").c_str()), 0)
      << std::ifstream(tmp / "run.log").rdbuf();
  ASSERT_TRUE(fs::exists(out / "viewer.html"));

  Browser browser;
  browser.command("POST", "/url", {{"url", "file://" + fs::absolute(out / "viewer.html").string()}});
  json state;
  for (int i = 0; i < 100; ++i) {
    state = browser.execute(
        "const v = window.regist3r_viewer; if (!v) return null;"
        "const gl = document.querySelector('canvas').getContext('webgl') ||"
        "           document.querySelector('canvas').getContext('webgl2');"
        "return {points: v.point_count, cameras: v.camera_count, renderer: gl ? gl.getParameter(gl.VERSION) : null,"
        "        counts: document.getElementById('counts').textContent};");
    if (!state.is_null()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_FALSE(state.is_null()) << "the viewer never became ready";
  std::printf("[  VIEWER  ] %s; WebGL: %s\n", state.at("counts").get<std::string>().c_str(), state.at("renderer").dump().c_str());
  EXPECT_GT(state.at("points").get<int>(), 0);
  EXPECT_EQ(state.at("cameras").get<int>(), 3);
  EXPECT_NE(state.at("counts").get<std::string>().find("points shown of"), std::string::npos);

  // The screenshot shows points: with the panels hidden, count the pixels that
  // differ from the background colour.
  browser.execute("document.querySelectorAll('.panel').forEach(p => p.style.visibility = 'hidden'); return null;");
  const std::string png_b64 = browser.command("GET", "/screenshot").get<std::string>();
  std::string png;
  {
    static const std::string digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    uint32_t acc = 0;
    int bits = 0;
    for (char c : png_b64) {
      const size_t v = digits.find(c);
      if (v == std::string::npos) continue;
      acc = acc << 6 | uint32_t(v);
      bits += 6;
      if (bits >= 8) {
        bits -= 8;
        png += char((acc >> bits) & 0xff);
      }
    }
  }
  const cv::Mat shot = cv::imdecode(std::vector<uint8_t>(png.begin(), png.end()), cv::IMREAD_COLOR);
  ASSERT_FALSE(shot.empty()) << "screenshot did not decode";
  cv::imwrite((tmp / "screenshot.png").string(), shot);
  const cv::Vec3b background(0x1d, 0x18, 0x15);  // #15181d, BGR
  size_t drawn = 0;
  for (int y = 0; y < shot.rows; ++y)
    for (int x = 0; x < shot.cols; ++x) {
      const cv::Vec3b p = shot.at<cv::Vec3b>(y, x);
      drawn += std::abs(p[0] - background[0]) + std::abs(p[1] - background[1]) + std::abs(p[2] - background[2]) > 24;
    }
  std::printf("[  VIEWER  ] screenshot %dx%d: %zu of %d pixels drawn\n", shot.cols, shot.rows, drawn,
              shot.cols * shot.rows);
  EXPECT_GT(drawn, size_t(shot.cols * shot.rows) / 100) << "a blank canvas? " << (tmp / "screenshot.png");
  browser.execute("document.querySelectorAll('.panel').forEach(p => p.style.visibility = ''); return null;");

  // Click a camera that is on screen and not under a panel: a non-root one when
  // there is one. The click goes through the browser's input pipeline.
  const json target = browser.execute(
      "const v = window.regist3r_viewer, canvas = document.querySelector('canvas'); let best = null;"
      "const root_index = JSON.parse(document.getElementById('scene-data').textContent).root;"
      "for (let i = 0; i < v.camera_count; ++i) {"
      "  const s = v.screen_position(i);"
      "  if (!s || !s.visible || document.elementFromPoint(s.x, s.y) !== canvas) continue;"
      "  const root = i === root_index;"
      "  if (!best || (best.root && !root)) best = {index: i, x: Math.round(s.x), y: Math.round(s.y), root: root};"
      "}"
      "return best;");
  ASSERT_FALSE(target.is_null()) << "no camera on screen to click";
  const json camera = browser.execute("return JSON.parse(document.getElementById('scene-data').textContent).cameras[" +
                                      std::to_string(target.at("index").get<int>()) + "];");
  const json actions = {
      {"actions",
       {{{"type", "pointer"},
         {"id", "mouse"},
         {"parameters", {{"pointerType", "mouse"}}},
         {"actions",
          {{{"type", "pointerMove"}, {"duration", 0}, {"origin", "viewport"}, {"x", target.at("x")}, {"y", target.at("y")}},
           {{"type", "pointerDown"}, {"button", 0}},
           {{"type", "pointerUp"}, {"button", 0}}}}}}}};
  browser.command("POST", "/actions", actions);
  json details;
  for (int i = 0; i < 50; ++i) {
    details = browser.execute(
        "const d = document.getElementById('details'), img = d.querySelector('img');"
        "return {shown: d.style.display === 'block', text: d.innerText, camera: d.dataset.camera,"
        "        image_loaded: !!img && img.complete && img.naturalWidth > 0};");
    if (details.at("shown").get<bool>() && details.at("image_loaded").get<bool>()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  const std::string text = details.at("text").get<std::string>();
  ASSERT_TRUE(details.at("shown").get<bool>()) << "the click at " << target.dump() << " showed no details";
  EXPECT_EQ(details.at("camera"), std::to_string(target.at("index").get<int>()));
  EXPECT_NE(text.find(camera.at("name").get<std::string>()), std::string::npos) << text;
  EXPECT_NE(text.find("depth\t" + std::to_string(camera.at("depth").get<int>())), std::string::npos) << text;
  const json scene_cameras = browser.execute("return JSON.parse(document.getElementById('scene-data').textContent).cameras;");
  const int parent = camera.at("parent").get<int>();
  EXPECT_NE(text.find(parent >= 0 ? scene_cameras.at(size_t(parent)).at("name").get<std::string>() : "none (root)"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("PnP\tok"), std::string::npos) << text;
  EXPECT_TRUE(details.at("image_loaded").get<bool>()) << "the camera's image from images/ did not load";
  std::printf("[  VIEWER  ] clicked camera %s: %s\n", target.dump().c_str(), text.c_str());

  // No errors on the console, from the page or from loading anything. A probe
  // error logged last shows that the log does catch console errors.
  browser.execute("console.error('regist3r-probe'); return null;");
  const json log = browser.command("POST", "/se/log", {{"type", "browser"}});
  bool probe_seen = false;
  for (const auto& entry : log) {
    const std::string level = entry.at("level").get<std::string>(), message = entry.at("message").get<std::string>();
    if (message.find("regist3r-probe") != std::string::npos) {
      probe_seen = level == "SEVERE";
      continue;
    }
    std::printf("[  CONSOLE ] %s %s\n", level.c_str(), message.c_str());
    EXPECT_NE(level, "SEVERE") << message;
  }
  EXPECT_TRUE(probe_seen) << "the browser log did not catch a console error: " << log.dump();
  if (!HasFailure()) fs::remove_all(tmp);
}

}  // namespace
