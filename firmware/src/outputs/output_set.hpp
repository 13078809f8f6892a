// Every configured telemetry output ([[outputs]]), fed once per frame by the loop.
//
// open() takes each entry's link from an OutputLinks (the platform's from the composition
// root, fakes in the unit tests) and allocates every buffer; publish() stamps the send
// time, encodes (native packet v1 or v2, or the MAVLink messages the output names), sends
// to each output honouring its rate_divider, and never blocks or allocates. A MAVLink
// output that answers TIMESYNC runs one thread that waits on its link for requests
// (hal::DatagramLink::waitReadable; docs/telemetry.md "Clock synchronisation"). Link errors are
// counted per kind, reported once per kind and then periodically, and the link is
// reopened with exponential backoff (DESIGN.md "Interfaces users see").
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "outputs/output_config.hpp"
#include "outputs/output_links.hpp"
#include "tagtruth/core/estimation/attitude_sample.hpp"
#include "tagtruth/hal/clock.hpp"
#include "tagtruth/hal/datagram_link.hpp"
#include "timebase/wall_clock_mapping.hpp"

namespace tagtruth::firmware {

class OutputSink;

// Per-output counters, for the run's statistics and the tests.
struct OutputCounters {
  std::uint64_t frames_seen = 0;  // publish() calls
  std::uint64_t sent = 0;         // packets (native) or messages (MAVLink) accepted
  std::uint64_t dropped = 0;      // lost to errors or while the link was down
  std::uint64_t reopens = 0;      // successful reopen() calls after an error
  std::uint64_t errors[hal::kLinkErrorKinds] = {};  // indexed by hal::LinkError
};

class OutputSet {
 public:
  OutputSet();
  ~OutputSet();
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  // Validates the entries, takes their links from `links` (used only during the call:
  // the set owns the links it gets) and opens them. On a configuration error returns
  // false and sets `error` to a message naming the entry (and its line). A destination
  // that is merely not reachable yet is not an error: it is retried with backoff.
  // wall: the run's loop-clock-to-UTC mapping, whose offset the native packet carries
  // (borrowed; must outlive the set). nullptr: the set keeps one of its own.
  bool open(const std::vector<OutputConfig>& outputs, OutputLinks& links, const hal::Clock& clock,
            std::string& error, const WallClockMapping* wall = nullptr);

  // Sets sample.send_time_ns, encodes and sends to every output. Never blocks, never
  // allocates.
  void publish(core::AttitudeSample& sample);

  // Packets, errors by kind, capture->send latency p50/p99/max.
  void printStats(std::FILE* out) const;

  // Where link errors are reported (default stderr); nullptr silences them.
  void setLog(std::FILE* log) { log_ = log; }

  [[nodiscard]] int size() const { return static_cast<int>(sinks_.size()); }
  [[nodiscard]] const OutputCounters& counters(int output) const;
  // Capture->send latency quantile over all published frames (ns, bucket upper bound).
  [[nodiscard]] std::int64_t latencyQuantileNs(double q) const;
  [[nodiscard]] std::int64_t latencyMaxNs() const;
  [[nodiscard]] std::uint64_t latencyCount() const;
  // TIMESYNC requests answered by a MAVLink output (its responder thread).
  [[nodiscard]] std::uint64_t timesyncAnswers(int output) const;

 private:
  struct Latency;
  const hal::Clock* clock_ = nullptr;
  const WallClockMapping* wall_ = nullptr;
  WallClockMapping own_wall_;  // when open() was given none
  std::FILE* log_ = stderr;
  std::vector<std::unique_ptr<OutputSink>> sinks_;
  std::unique_ptr<Latency> latency_;
};

}  // namespace tagtruth::firmware
