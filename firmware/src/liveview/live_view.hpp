// The operator's view (docs/live-view.md): a web page served by the box itself.
//
//   loop thread ──offer()──▶ FrameTap ──▶ worker thread: overlays, JPEG, read-outs,
//                 (no wait)                 video frames, photos
//                                            │ (mutex + condition, never the loop's)
//                                            ▼
//                              HTTP threads: page, MJPEG stream, server-sent events,
//                                            POST actions (token), control socket
//
// The loop's only contact is offer() (FrameTap, and RawRecorder for raw recording):
// neither waits, locks or allocates. Encoding happens at the configured rate and size on
// the worker thread; a slow or vanished browser only blocks its own HTTP thread until
// the write timeout drops it; the number of viewers is bounded and the excess gets 503.
//
// Viewing is read-only. Actions that write files or change state (photo, video, raw
// recording) need the configured token (`Authorization: Bearer <token>` or
// `X-Tagtruth-Token`); with no token configured they are refused. File names are chosen
// by the server, inside capture_dir.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "liveview/frame_tap.hpp"
#include "liveview/http_gate.hpp"
#include "liveview/live_view_config.hpp"
#include "recording/jpeg_codec.hpp"
#include "recording/raw_recorder.hpp"
#include "recording/video_recorder.hpp"
#include "tagtruth/core/geometry/camera_model.hpp"

namespace httplib {
class Server;
}

namespace tagtruth::firmware {

class ControlSocket;

// Result of an action (HTTP, control socket, command line).
struct ActionResult {
  bool ok = false;
  int http_status = 200;
  std::string message;  // file written, or what went wrong
};

class LiveView {
 public:
  // config_text: the configuration the run uses, copied into raw recordings as given
  // (Config::recording_toml: already without the token).
  LiveView(const LiveViewConfig& config, const core::CameraIntrinsics& intrinsics,
           std::string config_text);
  ~LiveView();
  LiveView(const LiveView&) = delete;
  LiveView& operator=(const LiveView&) = delete;

  // Binds the HTTP server (and control socket) and starts the threads.
  [[nodiscard]] bool start(std::string& error);
  void stop();

  // ---- loop thread: the one hook. Never blocks. ----
  void offer(const hal::Frame& frame, const core::AttitudeSample& sample,
             const core::DetectionSet& detections, const OverlayPose* pose = nullptr,
             const DetectorStatus* detector = nullptr);

  // ---- actions (any thread but the loop's) ----
  ActionResult takePhoto(bool with_overlay);
  ActionResult startVideo();
  ActionResult stopVideo();
  ActionResult startRaw(const std::string& directory = "");  // "" = server-chosen name
  ActionResult stopRaw();
  // Runs "photo", "photo overlay", "video start|stop", "raw start|stop", "status".
  ActionResult command(const std::string& line);

  [[nodiscard]] int port() const { return port_; }
  [[nodiscard]] std::string statusJson() const;
  [[nodiscard]] FrameTap& tap() { return tap_; }
  [[nodiscard]] int streamViewers() const { return streams_.load(); }

 private:
  void workerLoop();
  void serverSetup();
  static HttpGateConfig gateConfig(const LiveViewConfig& c);
  void encodeStream(const TapFrame& f);
  void updateStatus(const TapFrame& f);
  std::string chooseName(const char* prefix, const char* suffix);
  bool encodeOverlaid(const TapFrame& f, bool overlay, int width, int quality,
                      std::vector<std::uint8_t>& jpeg);

  const LiveViewConfig config_;
  const core::CameraIntrinsics K_;
  const std::string config_text_;
  FrameTap tap_;
  RawRecorder raw_;

  std::thread worker_, server_thread_;
  std::atomic<bool> running_{false};
  std::unique_ptr<httplib::Server> server_;
  HttpGate gate_;
  std::unique_ptr<ControlSocket> control_;
  int port_ = 0;
  std::atomic<int> streams_{0}, event_clients_{0};

  // Worker state (worker thread only).
  JpegEncoder encoder_;
  std::vector<std::uint8_t> scratch_, jpeg_;
  std::int64_t last_event_ns_ = 0, last_video_ns_ = 0;
  std::int64_t rate_t0_ns_ = 0;
  std::uint64_t rate_n0_ = 0;
  double loop_fps_ = 0.0;
  std::atomic<int> last_width_{0}, last_height_{0};  // of the last frame seen

  // Shared between the worker and the HTTP threads.
  mutable std::mutex hub_mutex_;
  std::condition_variable hub_cv_;
  std::shared_ptr<const std::vector<std::uint8_t>> stream_jpeg_;
  std::uint64_t stream_generation_ = 0;
  std::string status_json_ = "{}";
  std::uint64_t status_generation_ = 0;
  std::deque<std::string> history_;  // last minute of plot points, JSON arrays

  // Photo requests handed to the worker.
  std::mutex photo_mutex_;
  std::condition_variable photo_cv_;
  int photo_pending_ = 0;  // 0 none, 1 plain, 2 with overlay
  std::uint64_t photo_done_ = 0;
  ActionResult photo_result_;

  std::mutex video_mutex_;  // worker writes frames, actions start/stop
  VideoRecorder video_;
  std::string video_error_;
  std::mutex action_mutex_;  // one action at a time
  std::uint64_t name_counter_ = 0;
  bool raw_started_ = false;
};

}  // namespace tagtruth::firmware
