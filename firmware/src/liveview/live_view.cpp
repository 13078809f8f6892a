#include "liveview/live_view.hpp"

#include <httplib.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "liveview/control_socket.hpp"
#include "liveview/live_page.hpp"
#include "logging/json_text.hpp"
#include "recording/overlay.hpp"
#include "tagtruth/core/estimation/pivot_estimator.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tagtruth::firmware {
namespace {

using Json = nlohmann::ordered_json;  // keys in the order the page's code reads them

std::string resultJson(const ActionResult& r) {
  return jsonText(Json{{"ok", r.ok}, {"message", r.message}}) + "\n";
}

// Constant-time comparison: the time a wrong token takes says nothing about the right one.
bool sameToken(const std::string& a, const std::string& b) {
  unsigned diff = a.size() == b.size() ? 0u : 1u;
  for (std::size_t i = 0; i < a.size(); ++i)
    diff |= static_cast<unsigned>(a[i] ^ (i < b.size() ? b[i] : 0));
  return diff == 0;
}

// Decrements a viewer count when the last copy of the streaming callback goes away,
// however the connection ended.
struct ViewerSlot {
  std::atomic<int>& count;
  explicit ViewerSlot(std::atomic<int>& c) : count(c) {}
  ~ViewerSlot() { count.fetch_sub(1); }
  ViewerSlot(const ViewerSlot&) = delete;
  ViewerSlot& operator=(const ViewerSlot&) = delete;
};

constexpr const char* kBoundary = "tagtruthframe";

}  // namespace

LiveView::LiveView(const LiveViewConfig& config, const core::CameraIntrinsics& intrinsics,
                   std::string config_text)
    : config_(config),
      K_(intrinsics),
      config_text_(std::move(config_text)),
      tap_(config.max_width, config.max_height),
      raw_(config.max_width, config.max_height, config.raw_slots) {
  scratch_.resize(static_cast<std::size_t>(config.max_width) * config.max_height);
}

LiveView::~LiveView() {
  stop();
}

void LiveView::offer(const hal::Frame& frame, const core::AttitudeSample& sample,
                     const core::DetectionSet& detections, const OverlayPose* pose,
                     const DetectorStatus* detector) {
  tap_.offer(frame, sample, detections, pose, detector);
  raw_.offer(frame, sample.capture_utc_ns);
}

bool LiveView::start(std::string& error) {
  server_ = std::make_unique<httplib::Server>();
  serverSetup();
  // The server listens on loopback only; the public port is the gate's (http_gate.hpp).
  const int upstream_port = server_->bind_to_any_port("127.0.0.1");
  std::string gate_error;
  if (upstream_port <= 0 || !gate_.start(config_.bind_address, config_.port, upstream_port,
                                         gateConfig(config_), gate_error)) {
    error = "live view: cannot listen on " + config_.bind_address + ":" +
            std::to_string(config_.port) + " (address in use, or not an address of this box?" +
            (gate_error.empty() ? std::string(")") : "; " + gate_error + ")");
    server_.reset();
    return false;
  }
  port_ = gate_.port();
  if (!config_.control_socket.empty()) {
    control_ = std::make_unique<ControlSocket>();
    if (!control_->start(
            config_.control_socket,
            [this](const std::string& line) {
              const ActionResult r = command(line);
              return (r.ok ? "ok " : "error ") + r.message + "\n";
            },
            error)) {
      control_.reset();
      gate_.stop();
      server_.reset();
      return false;
    }
  }
  running_ = true;
  worker_ = std::thread([this] { workerLoop(); });
  server_thread_ = std::thread([this] { server_->listen_after_bind(); });
  return true;
}

void LiveView::stop() {
  if (!running_.exchange(false)) return;
  hub_cv_.notify_all();
  photo_cv_.notify_all();
  if (control_) control_->stop();
  // The gate first: closing every client connection ends the server's requests, so its
  // threads are free to be joined at once.
  gate_.stop();
  if (server_) server_->stop();
  if (server_thread_.joinable()) server_thread_.join();
  if (worker_.joinable()) worker_.join();
  {
    std::lock_guard<std::mutex> lock(video_mutex_);
    video_.stop();
  }
  raw_.stop();
  control_.reset();
  server_.reset();
}

// ---------------------------------------------------------------- worker thread

void LiveView::workerLoop() {
  const auto interval = [](double hz) {
    return static_cast<std::int64_t>(1e9 / std::max(0.1, hz));
  };
  const std::int64_t stream_ns = interval(config_.stream_fps);
  const std::int64_t events_ns = interval(config_.events_hz);
  const std::int64_t video_ns = interval(config_.video_fps);
  std::int64_t last_stream_ns = 0;
  rate_t0_ns_ = posix::monotonicNs();
  while (running_) {
    bool video_active = false;
    {
      std::lock_guard<std::mutex> lock(video_mutex_);
      video_active = video_.active();
    }
    const bool viewers = streams_.load() > 0;
    // Ask the tap for frames only as often as someone needs them.
    std::int64_t want = events_ns;
    if (viewers) want = std::min(want, stream_ns);
    if (video_active) want = std::min(want, video_ns);
    tap_.setInterval(want * 9 / 10);
    tap_.setWantPixels(viewers || video_active);

    const TapFrame* f = tap_.takeLatest();
    if (f == nullptr) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
      continue;
    }
    const std::int64_t now = posix::monotonicNs();
    last_width_ = f->width;
    last_height_ = f->height;
    if (now - last_event_ns_ >= events_ns * 9 / 10) {
      last_event_ns_ = now;
      updateStatus(*f);
    }
    if (!f->has_pixels) continue;

    int photo = 0;
    {
      std::lock_guard<std::mutex> lock(photo_mutex_);
      photo = photo_pending_;
    }
    if (photo != 0) {
      ActionResult r;
      std::vector<std::uint8_t> jpeg;
      if (!encodeOverlaid(*f, photo == 2, f->width, config_.video_quality, jpeg)) {
        r = {false, 500, "photo: " + encoder_.lastError()};
      } else {
        const std::string path = chooseName(photo == 2 ? "photo_overlay" : "photo", ".jpg");
        std::FILE* out = std::fopen(path.c_str(), "wb");
        const bool ok =
            out != nullptr && std::fwrite(jpeg.data(), 1, jpeg.size(), out) == jpeg.size();
        const std::string why = std::strerror(errno);
        if (out != nullptr && std::fclose(out) != 0 && ok)
          r = {false, 500, "photo: cannot write " + path + ": " + std::strerror(errno)};
        else if (!ok)
          r = {false, 500, "photo: cannot write " + path + ": " + why};
        else
          r = {true, 200, path};
      }
      std::lock_guard<std::mutex> lock(photo_mutex_);
      photo_pending_ = 0;
      photo_result_ = r;
      ++photo_done_;
      photo_cv_.notify_all();
    }
    if (viewers && now - last_stream_ns >= stream_ns * 9 / 10) {
      last_stream_ns = now;
      encodeStream(*f);
    }
    if (video_active && now - last_video_ns_ >= video_ns * 9 / 10) {
      last_video_ns_ = now;
      std::lock_guard<std::mutex> lock(video_mutex_);
      if (video_.active() &&
          !video_.addFrame(f->pixels.data(), f->width, f->height, f->width, f->sample)) {
        video_error_ = video_.error();
        std::fprintf(stderr, "tagtruth: video recording stopped: %s\n", video_error_.c_str());
        video_.stop();
      }
    }
  }
}

bool LiveView::encodeOverlaid(const TapFrame& f, bool overlay, int width, int quality,
                              std::vector<std::uint8_t>& jpeg) {
  const int w = width > 0 && width < f.width ? width : f.width;
  const int h =
      std::max(1, static_cast<int>(std::lround(static_cast<double>(f.height) * w / f.width)));
  if (w == f.width)
    std::memcpy(scratch_.data(), f.pixels.data(), static_cast<std::size_t>(w) * h);
  else
    resampleGrey(f.pixels.data(), f.width, f.height, f.width, scratch_.data(), w, h);
  if (overlay) {
    const GreyCanvas canvas{scratch_.data(), w, h, w};
    const double scale = static_cast<double>(w) / f.width;
    drawDetections(canvas, f.detections, scale);
    drawBodyAxes(canvas, K_, f.pose, scale);
    drawAttitudeBox(canvas, f.sample);
  }
  return encoder_.encodeGrey(scratch_.data(), w, h, w, quality, jpeg);
}

void LiveView::encodeStream(const TapFrame& f) {
  if (!encodeOverlaid(f, config_.stream_overlay, config_.stream_width, config_.jpeg_quality, jpeg_))
    return;
  auto frame = std::make_shared<const std::vector<std::uint8_t>>(jpeg_);
  {
    std::lock_guard<std::mutex> lock(hub_mutex_);
    stream_jpeg_ = std::move(frame);
    ++stream_generation_;
  }
  hub_cv_.notify_all();
}

void LiveView::updateStatus(const TapFrame& f) {
  const TapCounters c = tap_.counters();
  const std::int64_t now = posix::monotonicNs();
  if (now - rate_t0_ns_ >= 1'000'000'000LL) {
    loop_fps_ =
        static_cast<double>(c.offered - rate_n0_) * 1e9 / static_cast<double>(now - rate_t0_ns_);
    rate_t0_ns_ = now;
    rate_n0_ = c.offered;
  }
  const core::AttitudeSample& s = f.sample;
  const auto deg = [](double rad) { return jsonFixed(core::rad2deg(rad), 3); };
  const auto vec = [&](const core::Vec3& v) {
    return Json::array({deg(v.x()), deg(v.y()), deg(v.z())});
  };
  const double t = static_cast<double>(f.capture_time_ns) * 1e-9;
  const bool outlier = (s.flags & core::kFlagOutlierRejected) != 0;
  const Json att = Json::array({deg(s.attitude.roll), deg(s.attitude.pitch), deg(s.attitude.yaw)});
  const Json meas =
      s.has_measurement
          ? Json::array({deg(s.measured.roll), deg(s.measured.pitch), deg(s.measured.yaw)})
          : Json(nullptr);
  Json video;
  {
    std::lock_guard<std::mutex> lock(video_mutex_);
    video = {{"active", video_.active()},
             {"file", video_.path()},
             {"frames", video_.frames()},
             {"error", video_error_}};
  }
  const RawRecorderStatus rs = raw_.status();
  const Json raw = {{"active", rs.active},
                    {"dir", rs.directory},
                    {"frames", rs.written},
                    {"dropped", rs.dropped},
                    {"error", rs.error}};
  const bool initialised = (s.flags & core::kFlagFilterInitialised) != 0;
  std::string json =
      jsonText(Json{{"t", jsonFixed(t, 3)},
                    {"seq", f.sequence},
                    {"attitude", att},
                    {"meas", meas},
                    {"euler_rates", vec(s.euler_rates)},
                    {"body_rates", vec(s.body_rates)},
                    {"sigma", vec(s.sigma_attitude)},
                    {"sigma_rates", vec(s.sigma_body_rates)},
                    {"tags", s.tags_used},
                    {"outlier", outlier},
                    {"outliers", c.outliers},
                    {"fps", jsonFixed(loop_fps_, 1)},
                    {"latency_ms", jsonFixed(static_cast<double>(c.last_latency_ns) * 1e-6, 2)},
                    {"drops", c.gaps},
                    {"frames", c.offered},
                    {"calibrated", (s.flags & core::kFlagCalibrated) != 0},
                    {"initialised", initialised},
                    {"reproj_px", jsonFixed(s.reprojection_rms_px, 2)},
                    {"tracking", f.detector.tracking},
                    {"tags_tracked", f.detector.tags_tracked},
                    {"full_search", f.detector.full_search},
                    {"decimate", jsonFixed(f.detector.decimate, 2)},
                    {"tags_too_small", f.detector.tags_too_small},
                    {"tag_size", f.detector.tag_size},
                    {"pivot", core::pivotStateName(static_cast<core::PivotState>(s.pivot_state))},
                    {"pivot_prior", (s.flags & core::kFlagPivotPrior) != 0},
                    {"viewers", streams_.load()},
                    {"video", video},
                    {"raw", raw}});
  // Plot point: [t, roll, pitch, yaw, meas roll, pitch, yaw (or nulls), outlier].
  Json point = Json::array({jsonFixed(t, 3)});
  for (int k = 0; k < 3; ++k) point.push_back(initialised ? att[k] : Json(nullptr));
  for (int k = 0; k < 3; ++k) point.push_back(s.has_measurement ? meas[k] : Json(nullptr));
  point.push_back(outlier ? 1 : 0);
  {
    std::lock_guard<std::mutex> lock(hub_mutex_);
    status_json_ = std::move(json);
    ++status_generation_;
    history_.push_back(jsonText(point));
    // A minute of plot at events_hz.
    while (history_.size() > static_cast<std::size_t>(60.0 * std::max(1.0, config_.events_hz)))
      history_.pop_front();
  }
  hub_cv_.notify_all();
}

std::string LiveView::statusJson() const {
  std::lock_guard<std::mutex> lock(hub_mutex_);
  return status_json_;
}

std::string LiveView::chooseName(const char* prefix, const char* suffix) {
  ::mkdir(config_.capture_dir.c_str(), 0755);
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm);
  char name[96];
  std::snprintf(name, sizeof name, "%s_%s_%03llu%s", prefix, stamp,
                static_cast<unsigned long long>(++name_counter_ % 1000), suffix);
  return config_.capture_dir + "/" + name;
}

// ---------------------------------------------------------------- actions

ActionResult LiveView::takePhoto(bool with_overlay) {
  std::unique_lock<std::mutex> lock(photo_mutex_);
  const std::uint64_t target = photo_done_ + 1;
  photo_pending_ = with_overlay ? 2 : 1;
  tap_.requestFrame();
  if (!photo_cv_.wait_for(lock, std::chrono::seconds(3),
                          [&] { return photo_done_ >= target || !running_; }) ||
      photo_done_ < target) {
    photo_pending_ = 0;
    return {false, 503, "photo: no frame from the camera within 3 s"};
  }
  return photo_result_;
}

ActionResult LiveView::startVideo() {
  std::lock_guard<std::mutex> action(action_mutex_);
  std::lock_guard<std::mutex> lock(video_mutex_);
  if (video_.active()) return {false, 409, "video: already recording " + video_.path()};
  const int w = last_width_ > 0 ? last_width_.load() : K_.width;
  const int h = last_height_ > 0 ? last_height_.load() : K_.height;
  const std::string path = chooseName("video", ".avi");
  std::string error;
  video_error_.clear();
  last_video_ns_ = 0;
  if (!video_.start(path, w, h, config_.video_fps, config_.video_quality, error))
    return {false, 500, "video: " + error};
  return {true, 200, path};
}

ActionResult LiveView::stopVideo() {
  std::lock_guard<std::mutex> action(action_mutex_);
  std::lock_guard<std::mutex> lock(video_mutex_);
  if (!video_.active()) {
    if (!video_error_.empty())
      return {false, 409, "video: not recording (stopped: " + video_error_ + ")"};
    return {false, 409, "video: not recording"};
  }
  const std::string path = video_.path();
  const std::uint32_t frames = video_.stop();
  if (!video_.error().empty()) return {false, 500, "video: " + video_.error()};
  return {true, 200, path + " (" + std::to_string(frames) + " frames)"};
}

ActionResult LiveView::startRaw(const std::string& directory) {
  std::lock_guard<std::mutex> action(action_mutex_);
  if (raw_started_ && raw_.active())
    return {false, 409, "raw: already recording " + raw_.status().directory};
  raw_started_ = false;
  const std::string dir = directory.empty() ? chooseName("raw", "") : directory;
  std::string error;
  if (!raw_.start(dir, config_text_, error)) return {false, 500, "raw: " + error};
  raw_started_ = true;
  return {true, 200, dir};
}

ActionResult LiveView::stopRaw() {
  std::lock_guard<std::mutex> action(action_mutex_);
  if (!raw_started_) return {false, 409, "raw: not recording"};
  raw_started_ = false;
  const std::uint64_t n = raw_.stop();
  const RawRecorderStatus s = raw_.status();
  if (!s.error.empty())
    return {false, 500,
            "raw: stopped early: " + s.error + " (" + std::to_string(n) + " frames kept in " +
                s.directory + ")"};
  return {true, 200,
          s.directory + " (" + std::to_string(n) + " frames, " + std::to_string(s.dropped) +
              " dropped)"};
}

ActionResult LiveView::command(const std::string& raw_line) {
  std::string line = raw_line;
  while (!line.empty() && (line.back() == '\n' || line.back() == '\r' || line.back() == ' '))
    line.pop_back();
  if (line == "photo") return takePhoto(false);
  if (line == "photo overlay") return takePhoto(true);
  if (line == "video start") return startVideo();
  if (line == "video stop") return stopVideo();
  if (line == "raw start") return startRaw();
  if (line == "raw stop") return stopRaw();
  if (line == "status") return {true, 200, statusJson()};
  return {
      false, 400,
      "unknown command '" + line +
          "' (photo | photo overlay | video start | video stop | raw start | raw stop | status)"};
}

// ---------------------------------------------------------------- HTTP

HttpGateConfig LiveView::gateConfig(const LiveViewConfig& c) {
  HttpGateConfig g;
  g.header_timeout_ms = static_cast<int>(std::lround(c.header_timeout_s * 1000.0));
  g.max_connections =
      c.max_connections > 0 ? c.max_connections : c.max_streams + c.max_event_clients + 8;
  g.max_pending = c.max_pending;
  g.idle_timeout_ms = c.write_timeout_s * 1000;
  return g;
}

void LiveView::serverSetup() {
  httplib::Server& svr = *server_;
  // One thread for every connection the gate lets through, and one to spare: a request
  // that passed the gate never waits for a thread.
  const std::size_t threads = static_cast<std::size_t>(gateConfig(config_).max_connections + 1);
  svr.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // SO_REUSEADDR only: httplib's default adds SO_REUSEPORT, which would let a second
  // tagtruth share the port silently instead of failing to start.
  svr.set_socket_options([](int sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  svr.set_write_timeout(config_.write_timeout_s, 0);
  svr.set_read_timeout(5, 0);
  // One request per connection: each request's head then passes the gate's deadline.
  svr.set_keep_alive_max_count(1);
  svr.set_payload_max_length(4096);  // actions carry no body worth more

  svr.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-cache");
    res.set_content(kLivePage, "text/html; charset=utf-8");
  });
  svr.Get("/favicon.ico",
          [](const httplib::Request&, httplib::Response& res) { res.status = 204; });
  svr.Get("/status.json", [this](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-cache");
    res.set_content(statusJson(), "application/json");
  });
  svr.Get("/snapshot.jpg", [this](const httplib::Request&, httplib::Response& res) {
    std::shared_ptr<const std::vector<std::uint8_t>> jpeg;
    {
      std::lock_guard<std::mutex> lock(hub_mutex_);
      jpeg = stream_jpeg_;
    }
    if (!jpeg) {
      res.status = 503;
      res.set_content("no frame encoded yet (open /stream.mjpg)\n", "text/plain");
      return;
    }
    res.set_content(reinterpret_cast<const char*>(jpeg->data()), jpeg->size(), "image/jpeg");
  });

  svr.Get("/stream.mjpg", [this](const httplib::Request&, httplib::Response& res) {
    if (streams_.fetch_add(1) >= config_.max_streams) {
      streams_.fetch_sub(1);
      res.status = 503;
      res.set_header("Retry-After", "5");
      res.set_content("too many viewers (at most " + std::to_string(config_.max_streams) + ")\n",
                      "text/plain");
      return;
    }
    auto slot = std::make_shared<ViewerSlot>(streams_);
    res.set_header("Cache-Control", "no-cache, no-store");
    res.set_content_provider(
        std::string("multipart/x-mixed-replace; boundary=") + kBoundary,
        [this, slot, generation = std::uint64_t{0}](std::size_t, httplib::DataSink& sink) mutable {
          std::shared_ptr<const std::vector<std::uint8_t>> jpeg;
          {
            std::unique_lock<std::mutex> lock(hub_mutex_);
            hub_cv_.wait_for(lock, std::chrono::milliseconds(500),
                             [&] { return stream_generation_ != generation || !running_; });
            if (!running_) return false;
            if (stream_generation_ == generation) return true;  // nothing new yet
            generation = stream_generation_;
            jpeg = stream_jpeg_;
          }
          const std::string head =
              std::string("--") + kBoundary +
              "\r\nContent-Type: image/jpeg\r\nContent-Length: " + std::to_string(jpeg->size()) +
              "\r\n\r\n";
          return sink.write(head.data(), head.size()) &&
                 sink.write(reinterpret_cast<const char*>(jpeg->data()), jpeg->size()) &&
                 sink.write("\r\n", 2);
        });
  });

  svr.Get("/events", [this](const httplib::Request&, httplib::Response& res) {
    if (event_clients_.fetch_add(1) >= config_.max_event_clients) {
      event_clients_.fetch_sub(1);
      res.status = 503;
      res.set_header("Retry-After", "5");
      res.set_content("too many event clients\n", "text/plain");
      return;
    }
    auto slot = std::make_shared<ViewerSlot>(event_clients_);
    res.set_header("Cache-Control", "no-cache");
    res.set_content_provider(
        "text/event-stream", [this, slot, generation = std::uint64_t{0}, history_sent = false](
                                 std::size_t, httplib::DataSink& sink) mutable {
          std::string out;
          {
            std::unique_lock<std::mutex> lock(hub_mutex_);
            if (!history_sent) {
              history_sent = true;
              out = "retry: 2000\nevent: history\ndata: [";
              for (std::size_t i = 0; i < history_.size(); ++i) out += (i ? "," : "") + history_[i];
              out += "]\n\n";
            } else {
              hub_cv_.wait_for(lock, std::chrono::seconds(1),
                               [&] { return status_generation_ != generation || !running_; });
              if (!running_) return false;
              if (status_generation_ == generation) {
                out = ": idle\n\n";  // keeps proxies open and finds vanished clients
              } else {
                generation = status_generation_;
                out = "data: " + status_json_ + "\n\n";
              }
            }
          }
          return sink.write(out.data(), out.size());
        });
  });

  // Actions: POST with the token.
  auto action = [this](auto fn) {
    return [this, fn](const httplib::Request& req, httplib::Response& res) {
      ActionResult r;
      std::string given;
      const std::string auth = req.get_header_value("Authorization");
      if (auth.rfind("Bearer ", 0) == 0)
        given = auth.substr(7);
      else if (req.has_header("X-Tagtruth-Token"))
        given = req.get_header_value("X-Tagtruth-Token");
      if (config_.token.empty()) {
        r = {false, 403, "actions are disabled: no [liveview] token in the configuration"};
      } else if (given.empty()) {
        r = {false, 401, "this action needs the token (Authorization: Bearer <token>)"};
        res.set_header("WWW-Authenticate", "Bearer realm=\"tagtruth\"");
      } else if (!sameToken(given, config_.token)) {
        r = {false, 403, "wrong token"};
      } else {
        r = fn(req);
      }
      res.status = r.http_status;
      res.set_content(resultJson(r), "application/json");
    };
  };
  svr.Post("/api/photo", action([this](const httplib::Request& req) {
             return takePhoto(req.get_param_value("overlay") == "1");
           }));
  svr.Post("/api/video/start", action([this](const httplib::Request&) { return startVideo(); }));
  svr.Post("/api/video/stop", action([this](const httplib::Request&) { return stopVideo(); }));
  svr.Post("/api/raw/start", action([this](const httplib::Request&) { return startRaw(); }));
  svr.Post("/api/raw/stop", action([this](const httplib::Request&) { return stopRaw(); }));
  svr.Get(R"(/api/.*)", [](const httplib::Request&, httplib::Response& res) {
    res.status = 405;
    res.set_header("Allow", "POST");
    res.set_content(resultJson({false, 405, "actions are POST requests"}), "application/json");
  });
}

}  // namespace tagtruth::firmware
