// [liveview] settings (docs/live-view.md), in a header of its own so the configuration can hold
// them without pulling in the server.
#pragma once

#include <string>

namespace tagtruth::firmware {

struct LiveViewConfig {
  bool enabled = true;                   // tagtruth run serves the page (--no-live: off)
  std::string bind_address = "0.0.0.0";  // anyone at the facility; "127.0.0.1" for local only
  int port = 8080;                       // 0: an ephemeral port (tests), see port()
  double stream_fps = 10.0;              // MJPEG encode rate
  int stream_width = 640;                // stream scaled to this width (0: full size)
  int jpeg_quality = 75;
  bool stream_overlay = true;  // burn tag outlines, axes, attitude into the stream
  int max_streams = 4;         // concurrent MJPEG viewers; more get 503
  int max_event_clients = 8;   // concurrent SSE clients; more get 503
  double events_hz = 10.0;     // read-out updates pushed per second
  int write_timeout_s = 2;     // a client that does not read is dropped after this
  // The gate in front of the server (http_gate.hpp): a request's whole head within
  // header_timeout_s of connecting; at most max_pending connections still sending theirs
  // (the oldest is dropped); at most max_connections served at once (0: max_streams +
  // max_event_clients + 8; more get 503).
  double header_timeout_s = 3.0;
  int max_pending = 64;
  int max_connections = 0;
  std::string token;                     // actions need it; empty: actions refused
  std::string capture_dir = "captures";  // photos, videos and raw recordings go here
  double video_fps = 15.0;               // AVI frame rate (frames taken at this rate)
  int video_quality = 85;
  std::string control_socket;               // unix socket path for actions; empty: none
  int max_width = 1920, max_height = 1200;  // largest frame accepted (buffers sized once)
  int raw_slots = 16;                       // raw-recording ring depth
};

}  // namespace tagtruth::firmware
