#include "outputs/output_set.hpp"

#include <array>
#include <atomic>
#include <chrono>
#include <cstring>
#include <mutex>
#include <thread>

#include "tagtruth/core/realtime/latency_histogram.hpp"
#include "tagtruth/core/wire/cobs.hpp"
#include "tagtruth/core/wire/mavlink.hpp"
#include "tagtruth/core/wire/telemetry_packet.hpp"

namespace tagtruth::firmware {

namespace {

constexpr std::int64_t kNsPerMs = 1'000'000;
constexpr std::int64_t kHeartbeatPeriodNs = 1'000 * kNsPerMs;  // MAVLink: HEARTBEAT at 1 Hz
constexpr std::int64_t kFirstBackoffNs = 50 * kNsPerMs;
constexpr std::int64_t kMaxBackoffNs = 2'000 * kNsPerMs;
// The backoff returns to its first step only after the link has stayed healthy this
// long, so a destination that fails right after every reopen (nobody listening: the
// first datagram goes out, the ICMP error comes back) still backs off exponentially.
constexpr std::int64_t kHealthyAfterNs = 5'000 * kNsPerMs;
constexpr std::int64_t kSummaryPeriodNs = 10'000 * kNsPerMs;
constexpr std::size_t kSerialTxCapacity = 8192;
constexpr int kResponderPollMs = 50;  // how soon the TIMESYNC responder sees a stop
constexpr int kResponderBatch = 16;   // datagrams read per lock

int kindIndex(hal::LinkError e) {
  return static_cast<int>(e);
}

}  // namespace

struct OutputSet::Latency {
  core::LatencyHistogram histogram;
};

// One [[outputs]] entry: its encoder, its link and its error bookkeeping.
class OutputSink {
 public:
  OutputSink(const OutputConfig& config, int number, const hal::Clock& clock)
      : config_(config),
        number_(number),
        clock_(clock),
        mavlink_(static_cast<std::uint8_t>(config.system_id),
                 static_cast<std::uint8_t>(config.component_id)) {}
  ~OutputSink() {
    stop_ = true;
    if (responder_.joinable()) responder_.join();
  }
  OutputSink(const OutputSink&) = delete;
  OutputSink& operator=(const OutputSink&) = delete;

  bool init(OutputLinks& links, std::string& error) {
    native_ = config_.format == "native";
    const std::string format =
        native_ ? "native v" + std::to_string(config_.packet_version) : config_.format;
    const int default_port = native_ ? kNativeDefaultPort : kMavlinkDefaultPort;
    if (config_.kind == "udp") {
      const std::string dest = config_.destination.empty() ? "127.0.0.1" : config_.destination;
      UdpOutputLink link = links.createUdp(config_, dest, default_port, error);
      if (!link.link) return false;
      description_ =
          std::string(link.multicast ? "udp multicast " : "udp ") + format + " " + link.address;
      udp_ = std::move(link.link);
    } else {
      auto port = links.createSerial(config_, kSerialTxCapacity, error);
      if (!port) return false;
      description_ =
          "serial " + format + " " + config_.destination + " @" + std::to_string(config_.baud);
      serial_ = std::move(port);
    }
    packet_.resize(core::kMavlinkMaxFrame > core::kTelemetryMaxPacketSize
                       ? core::kMavlinkMaxFrame
                       : core::kTelemetryMaxPacketSize);
    framed_.resize(core::cobsMaxEncodedSize(packet_.size()) + 1);
    return true;
  }

  // First open, at start-up. A destination that is not there yet is not fatal.
  void start(std::int64_t now_ns, std::FILE* log) {
    const hal::Status st = reopenLink();
    if (st == hal::Status::kOk) {
      afterOpen();
      up_since_ns_ = now_ns;
    } else {
      noteError(log);
      goDown(now_ns);
    }
    next_summary_ns_ = now_ns + kSummaryPeriodNs;
    next_heartbeat_ns_ = now_ns;
    // TIMESYNC answers must leave within a few ms of the request (PX4 drops round trips
    // over 10 ms), far sooner than the next frame: a thread waits for them.
    if (!native_ && (config_.messages & kAnswerTimesync) != 0)
      responder_ = std::thread([this] { respondToTimesync(); });
  }

  void publish(const core::AttitudeSample& s, std::int64_t now_ns, std::int64_t wall_offset_ns,
               std::FILE* log) {
    ++counters_.frames_seen;
    maybeSummarise(now_ns, log);
    const bool heartbeat_due = !native_ && periodicMessages() > 0 && now_ns >= next_heartbeat_ns_;
    const bool frame_due =
        (counters_.frames_seen - 1) % static_cast<std::uint64_t>(config_.rate_divider) == 0;
    if (!heartbeat_due && !frame_due) return;
    const int messages =
        native_ ? 1 : (frame_due ? frameMessages(s) : 0) + (heartbeat_due ? periodicMessages() : 0);
    if (messages == 0) return;
    // The TIMESYNC responder shares the link and the encoder's sequence byte.
    std::unique_lock<std::mutex> lock(link_mutex_, std::defer_lock);
    if (!native_) lock.lock();
    if (heartbeat_due) {
      // Keep a 1 Hz average even though frames come at irregular times; after a long
      // stall send one heartbeat, not a burst.
      next_heartbeat_ns_ += kHeartbeatPeriodNs;
      if (next_heartbeat_ns_ <= now_ns) next_heartbeat_ns_ = now_ns + kHeartbeatPeriodNs;
    }

    if (down_) {
      if (now_ns < retry_at_ns_) {
        counters_.dropped += static_cast<std::uint64_t>(messages);
        return;
      }
      if (reopenLink() != hal::Status::kOk) {
        noteError(log);
        goDown(now_ns);
        counters_.dropped += static_cast<std::uint64_t>(messages);
        return;
      }
      down_ = false;
      ++counters_.reopens;
      up_since_ns_ = now_ns;
      afterOpen();
    } else if (now_ns - up_since_ns_ >= kHealthyAfterNs) {
      backoff_ns_ = kFirstBackoffNs;
    }
    if (serial_) (void)serial_->flush();  // errors show on the write below

    if (native_) {
      const core::TelemetryPacket p = core::telemetryFromSample(
          s, native_sequence_, wall_offset_ns, static_cast<std::uint16_t>(config_.packet_version));
      const std::size_t n = core::encodeTelemetry(p, packet_);
      if (transmit(n, now_ns, log)) ++native_sequence_;
      return;
    }
    const std::uint64_t accounted = counters_.sent + counters_.dropped;
    const bool periodic_sent = !heartbeat_due || sendPeriodic(s, now_ns, wall_offset_ns, log);
    if (periodic_sent && frame_due) (void)sendFrame(s, now_ns, log);
    // A lost message ends the frame (the link went down): the ones not tried are lost too.
    counters_.dropped +=
        static_cast<std::uint64_t>(messages) - (counters_.sent + counters_.dropped - accounted);
  }

  void printStats(std::FILE* out) const {
    std::fprintf(out, "  output %d (%s%s%s): %llu frames, %llu %s sent, %llu dropped, %llu reopens",
                 number_, description_.c_str(), config_.line > 0 ? ", line " : "",
                 config_.line > 0 ? std::to_string(config_.line).c_str() : "",
                 static_cast<unsigned long long>(counters_.frames_seen),
                 static_cast<unsigned long long>(counters_.sent), native_ ? "packets" : "messages",
                 static_cast<unsigned long long>(counters_.dropped),
                 static_cast<unsigned long long>(counters_.reopens));
    printErrors(out, counters_.errors);
    if (responder_.joinable())
      std::fprintf(out, "; %llu TIMESYNC requests answered",
                   static_cast<unsigned long long>(timesync_answers_.load()));
    std::fprintf(out, "\n");
  }

  [[nodiscard]] const OutputCounters& counters() const { return counters_; }
  [[nodiscard]] std::uint64_t timesyncAnswers() const { return timesync_answers_.load(); }

 private:
  bool wants(std::uint32_t bit) const { return (config_.messages & bit) != 0; }

  // HEARTBEAT and SYSTEM_TIME, once a second.
  int periodicMessages() const { return int{wants(kSendHeartbeat)} + int{wants(kSendSystemTime)}; }

  // Messages of one frame. ODOMETRY waits for the filter's first state: a flight stack
  // must not fuse the identity attitude of a filter that has none.
  int frameMessages(const core::AttitudeSample& s) const {
    const bool initialised = (s.flags & core::kFlagFilterInitialised) != 0;
    return int{wants(kSendAttitude)} + int{wants(kSendAttitudeQuaternion)} +
           int{wants(kSendOdometry) && initialised};
  }

  // Each returns false when a message was lost (the link went down: stop this frame).
  bool sendPeriodic(const core::AttitudeSample& s, std::int64_t now_ns, std::int64_t wall_offset_ns,
                    std::FILE* log) {
    if (wants(kSendHeartbeat)) {
      core::MavlinkHeartbeat hb;
      hb.system_status =
          (s.flags & core::kFlagFilterInitialised) ? core::kMavStateActive : core::kMavStateStandby;
      if (!transmit(mavlink_.encode(hb, packet_), now_ns, log)) return false;
    }
    if (wants(kSendSystemTime)) {
      // Maps the box's monotonic clock (time_boot_ms, ODOMETRY's time_usec) onto Unix time.
      core::MavlinkSystemTime st;
      st.time_unix_usec = static_cast<std::uint64_t>((now_ns + wall_offset_ns) / 1000);
      st.time_boot_ms = core::mavlinkTimeBootMs(now_ns);
      if (!transmit(mavlink_.encode(st, packet_), now_ns, log)) return false;
    }
    return true;
  }

  bool sendFrame(const core::AttitudeSample& s, std::int64_t now_ns, std::FILE* log) {
    if (wants(kSendAttitude) &&
        !transmit(mavlink_.encode(core::mavlinkAttitudeFromSample(s), packet_), now_ns, log))
      return false;
    if (wants(kSendAttitudeQuaternion) &&
        !transmit(mavlink_.encode(core::mavlinkAttitudeQuaternionFromSample(s), packet_), now_ns,
                  log))
      return false;
    if (wants(kSendOdometry) && (s.flags & core::kFlagFilterInitialised) != 0 &&
        !transmit(mavlink_.encode(core::mavlinkOdometryFromSample(s), packet_), now_ns, log))
      return false;
    return true;
  }

  // The responder thread: waits for datagrams from the destination (UDP) or bytes from
  // the device (serial), and answers every TIMESYNC request at once. Its buffers are its
  // own; the link is shared under the lock.
  void respondToTimesync() {
    std::array<std::uint8_t, 2048> datagram{};
    std::array<std::uint8_t, core::kMavlinkMaxFrame> reply{};
    core::MavlinkParser parser;
    while (!stop_) {
      bool down = false;
      {
        const std::lock_guard<std::mutex> lock(link_mutex_);
        down = down_;
      }
      if (down) {  // wait for the loop to reopen the link
        std::this_thread::sleep_for(std::chrono::milliseconds(kResponderPollMs));
        continue;
      }
      // Outside the lock: the loop keeps sending while we wait.
      const hal::Status ready =
          udp_ ? udp_->waitReadable(kResponderPollMs) : serial_->waitReadable(kResponderPollMs);
      if (ready == hal::Status::kNotSupported) return;  // a send-only link: nothing to answer
      if (ready != hal::Status::kOk) continue;
      const std::lock_guard<std::mutex> lock(link_mutex_);
      if (down_) continue;
      // A bounded batch per lock, so a flood of datagrams cannot hold up the loop.
      for (int k = 0; k < kResponderBatch; ++k) {
        std::size_t n = 0;
        const hal::Status st = udp_ ? udp_->receive(datagram, n) : serial_->read(datagram, n);
        if (st != hal::Status::kOk) {
          // An ICMP error meant for the sender (nobody listening) surfaces here when we
          // read first: hand it to the loop, which counts it and backs off as for a send.
          if (st != hal::Status::kWouldBlock) receive_error_ = st;
          break;
        }
        const std::int64_t received_ns = clock_.monotonicNs();
        for (std::size_t i = 0; i < n; ++i) {
          if (parser.push(datagram[i])) answerTimesync(parser.message(), received_ns, reply);
        }
      }
    }
  }

  void answerTimesync(const core::MavlinkMessage& m, std::int64_t received_ns,
                      std::span<std::uint8_t> reply) {
    if (m.msgid != core::kMavlinkMsgTimesync) return;
    const core::MavlinkTimesync request = core::decodeMavlinkTimesync(m);
    if (request.tc1 != 0) return;  // an answer (to someone else), not a request
    if (request.target_system != 0 && request.target_system != config_.system_id) return;
    core::MavlinkTimesync answer;
    answer.ts1 = request.ts1;
    answer.target_system = m.sysid;
    answer.target_component = m.compid;
    // tc1 = the middle of our hold time: the requester's estimate (tc1 minus the middle
    // of its round trip) then carries no bias from how long we held the request.
    const std::int64_t now_ns = clock_.monotonicNs();
    answer.tc1 = received_ns + (now_ns - received_ns) / 2;
    const std::size_t len = mavlink_.encode(answer, reply);
    const std::span<const std::uint8_t> frame(reply.data(), len);
    const hal::Status st = udp_ ? udp_->send(frame) : serial_->write(frame);
    if (len > 0 && st == hal::Status::kOk) ++timesync_answers_;
  }

  hal::Status reopenLink() { return udp_ ? udp_->reopen() : serial_->reopen(); }
  hal::LinkError lastError() const { return udp_ ? udp_->lastError() : serial_->lastError(); }
  int lastErrno() const { return udp_ ? udp_->lastErrno() : serial_->lastErrno(); }

  void afterOpen() {
    // A serial reader may hold half a frame from before: a delimiter ends it.
    if (serial_ && native_) {
      const std::uint8_t delimiter = core::kCobsDelimiter;
      (void)serial_->write({&delimiter, 1});
    }
  }

  // Exponential backoff: 50 ms, 100 ms, ... 2 s between attempts while failures go on.
  void goDown(std::int64_t now_ns) {
    down_ = true;
    retry_at_ns_ = now_ns + backoff_ns_;
    backoff_ns_ = backoff_ns_ * 2 > kMaxBackoffNs ? kMaxBackoffNs : backoff_ns_ * 2;
  }

  // Sends one encoded message of n bytes. Returns false if the message was lost.
  bool transmit(std::size_t n, std::int64_t now_ns, std::FILE* log) {
    hal::Status st = hal::Status::kInvalidArgument;
    if (receive_error_ != hal::Status::kOk) {
      st = receive_error_;  // the responder saw the link fail (lastError() says how)
      receive_error_ = hal::Status::kOk;
    } else if (n > 0 && udp_) {
      st = udp_->send({packet_.data(), n});
    } else if (n > 0 && native_) {
      const std::size_t m = core::cobsEncode({packet_.data(), n}, framed_);
      framed_[m] = core::kCobsDelimiter;
      st = serial_->write({framed_.data(), m + 1});
    } else if (n > 0) {
      st = serial_->write({packet_.data(), n});  // MAVLink frames carry their own sync byte
    }
    if (st == hal::Status::kOk) {
      ++counters_.sent;
      return true;
    }
    ++counters_.dropped;
    if (st == hal::Status::kInvalidArgument) return false;  // cannot happen: buffers sized in init
    noteError(log);
    if (st != hal::Status::kWouldBlock) goDown(now_ns);
    return false;
  }

  void noteError(std::FILE* log) {
    const hal::LinkError kind = lastError();
    const int k = kindIndex(kind);
    ++counters_.errors[k];
    if (!reported_[k] && log != nullptr) {
      reported_[k] = true;
      char buf[128];
      const std::string_view detail = udp_ ? udp_->lastErrorDetail() : std::string_view{};
      const std::string text = detail.empty()
                                   ? std::string(::strerror_r(lastErrno(), buf, sizeof buf))
                                   : std::string(detail);
      const bool transient = kind == hal::LinkError::kWouldBlock;
      const char* what_next =
          transient ? "packets are dropped while the device does not drain"
          : kind == hal::LinkError::kUnresolved
              ? "packets are dropped while the name is looked up again in the background"
              : "the link is reopened with backoff";
      std::fprintf(log,
                   "tagtruth: output %d (%s, config line %d): %s (%s); %s, further errors are "
                   "counted and summarised every %lld s\n",
                   number_, description_.c_str(), config_.line, hal::linkErrorName(kind),
                   text.c_str(), what_next,
                   static_cast<long long>(kSummaryPeriodNs / 1'000'000'000));
      std::fflush(log);
      last_summary_errors_[k] = counters_.errors[k];
    }
  }

  void maybeSummarise(std::int64_t now_ns, std::FILE* log) {
    if (now_ns < next_summary_ns_) return;
    next_summary_ns_ = now_ns + kSummaryPeriodNs;
    std::uint64_t delta[hal::kLinkErrorKinds] = {};
    bool any = false;
    for (int k = 0; k < hal::kLinkErrorKinds; ++k) {
      delta[k] = counters_.errors[k] - last_summary_errors_[k];
      last_summary_errors_[k] = counters_.errors[k];
      any = any || delta[k] != 0;
    }
    if (!any || log == nullptr) return;
    std::fprintf(log, "tagtruth: output %d (%s): in the last %lld s", number_, description_.c_str(),
                 static_cast<long long>(kSummaryPeriodNs / 1'000'000'000));
    printErrors(log, delta);
    std::fprintf(log, "; %llu dropped, %llu reopens in total; link %s\n",
                 static_cast<unsigned long long>(counters_.dropped),
                 static_cast<unsigned long long>(counters_.reopens), down_ ? "down" : "up");
    std::fflush(log);
  }

  static void printErrors(std::FILE* out, const std::uint64_t* errors) {
    bool any = false;
    for (int k = 1; k < hal::kLinkErrorKinds; ++k) {
      if (errors[k] == 0) continue;
      std::fprintf(out, "%s %s %llu",
                   any ? "," : "; errors:", hal::linkErrorName(static_cast<hal::LinkError>(k)),
                   static_cast<unsigned long long>(errors[k]));
      any = true;
    }
    if (!any) std::fprintf(out, "; no errors");
  }

  OutputConfig config_;
  int number_;
  const hal::Clock& clock_;
  bool native_ = true;
  std::string description_;
  std::unique_ptr<hal::DatagramLink> udp_;   // kind udp, or
  std::unique_ptr<hal::SerialLink> serial_;  // kind serial
  std::vector<std::uint8_t> packet_;         // one encoded message
  std::vector<std::uint8_t> framed_;         // COBS-framed packet for serial
  core::MavlinkEncoder mavlink_;
  std::uint32_t native_sequence_ = 0;
  std::int64_t next_heartbeat_ns_ = 0;

  bool down_ = false;
  std::int64_t retry_at_ns_ = 0;
  std::int64_t backoff_ns_ = kFirstBackoffNs;
  std::int64_t up_since_ns_ = 0;
  bool reported_[hal::kLinkErrorKinds] = {};
  std::uint64_t last_summary_errors_[hal::kLinkErrorKinds] = {};
  std::int64_t next_summary_ns_ = 0;
  OutputCounters counters_;

  std::mutex link_mutex_;  // MAVLink: the loop and the TIMESYNC responder share the link
  std::thread responder_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> timesync_answers_{0};
  hal::Status receive_error_ = hal::Status::kOk;  // under link_mutex_
};

OutputSet::OutputSet() : latency_(std::make_unique<Latency>()) {}
OutputSet::~OutputSet() = default;

bool OutputSet::open(const std::vector<OutputConfig>& outputs, OutputLinks& links,
                     const hal::Clock& clock, std::string& error, const WallClockMapping* wall) {
  clock_ = &clock;
  wall_ = wall;
  if (wall_ == nullptr) own_wall_.start(clock);
  sinks_.clear();
  latency_ = std::make_unique<Latency>();
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const OutputConfig& c = outputs[i];
    const int number = static_cast<int>(i) + 1;
    const std::string where = "[[outputs]] entry " + std::to_string(number) +
                              (c.line > 0 ? " (line " + std::to_string(c.line) + ")" : "");
    auto bad = [&](const std::string& what) {
      error = where + ": " + what;
      sinks_.clear();
      return false;
    };
    if (c.kind != "udp" && c.kind != "serial")
      return bad("kind '" + c.kind + "' is not one of udp, serial");
    if (c.format != "native" && c.format != "mavlink")
      return bad("format '" + c.format + "' is not one of native, mavlink");
    if (c.kind == "serial" && c.destination.empty())
      return bad("a serial output needs destination = the device path (e.g. /dev/ttyUSB0)");
    if (c.rate_divider < 1) return bad("rate_divider must be 1 or more");
    if (c.system_id < 1 || c.system_id > 255) return bad("system_id must be in 1..255");
    if (c.component_id < 1 || c.component_id > 255) return bad("component_id must be in 1..255");
    if (c.packet_version != 1 && c.packet_version != 2) return bad("packet_version must be 1 or 2");
    if (c.format == "mavlink" && c.messages == 0)
      return bad("messages must name at least one message");
    auto sink = std::make_unique<OutputSink>(c, number, clock);
    std::string why;
    if (!sink->init(links, why)) return bad(why);
    sinks_.push_back(std::move(sink));
  }
  const std::int64_t now = clock.monotonicNs();
  for (auto& s : sinks_) s->start(now, log_);
  return true;
}

void OutputSet::publish(core::AttitudeSample& sample) {
  if (clock_ == nullptr) return;
  const std::int64_t now = clock_->monotonicNs();
  // The run's one mapping of the loop clock to UTC (a step is recorded, not applied).
  if (wall_ == nullptr) (void)own_wall_.follow(*clock_);
  const std::int64_t wall_offset = (wall_ != nullptr ? *wall_ : own_wall_).offsetNs();
  sample.send_time_ns = now;
  for (auto& s : sinks_) s->publish(sample, now, wall_offset, log_);
  latency_->histogram.record(sample.send_time_ns - sample.capture_time_ns);
}

void OutputSet::printStats(std::FILE* out) const {
  std::fprintf(out, "outputs: %d\n", size());
  for (const auto& s : sinks_) s->printStats(out);
  const core::LatencyHistogram& h = latency_->histogram;
  std::fprintf(
      out,
      "latency capture->send over %llu frames: p50 %.3f ms, p99 %.3f ms, max %.3f ms "
      "(histogram buckets, within 3 %%)\n",
      static_cast<unsigned long long>(h.count()), static_cast<double>(h.percentileNs(0.50)) * 1e-6,
      static_cast<double>(h.percentileNs(0.99)) * 1e-6, static_cast<double>(h.maxNs()) * 1e-6);
  if (h.negative() > 0)
    std::fprintf(out, "  %llu frames had a capture time after their send time (clock mismatch)\n",
                 static_cast<unsigned long long>(h.negative()));
}

const OutputCounters& OutputSet::counters(int output) const {
  return sinks_.at(static_cast<std::size_t>(output))->counters();
}
std::int64_t OutputSet::latencyQuantileNs(double q) const {
  return latency_->histogram.percentileNs(q);
}
std::int64_t OutputSet::latencyMaxNs() const {
  return latency_->histogram.maxNs();
}
std::uint64_t OutputSet::latencyCount() const {
  return latency_->histogram.count();
}
std::uint64_t OutputSet::timesyncAnswers(int output) const {
  return sinks_.at(static_cast<std::size_t>(output))->timesyncAnswers();
}

}  // namespace tagtruth::firmware
