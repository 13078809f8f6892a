// The loop's frame rate with 0, 1 and 5 live-view viewers, and with
// one viewer that never reads. A synthetic loop stands in for the real one: per frame a
// CPU-bound stand-in for detection (blur + gradient passes over a 640x480 frame), then
// LiveView::offer(). Viewers are real HTTP clients on 127.0.0.1 reading the MJPEG stream.
// The machine is shared: read the ratios, not the absolute numbers.
//   build/<dir>/tests/bench_liveview
#include <arpa/inet.h>
#include <benchmark/benchmark.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "liveview/live_view.hpp"
#include "tagtruth/posix/monotonic_ns.hpp"

namespace tf = tagtruth::firmware;
namespace core = tagtruth::core;

namespace {

constexpr int kW = 640, kH = 480;

// ~ a few milliseconds of memory-bound work, like a detector's passes over the image.
std::uint32_t detectionStandIn(const std::vector<std::uint8_t>& img,
                               std::vector<std::uint8_t>& tmp) {
  std::uint32_t acc = 0;
  for (int pass = 0; pass < 6; ++pass) {
    for (int y = 1; y < kH - 1; ++y)
      for (int x = 1; x < kW - 1; ++x) {
        const int i = y * kW + x;
        const int gx = img[i + 1] - img[i - 1], gy = img[i + kW] - img[i - kW];
        tmp[i] =
            static_cast<std::uint8_t>((img[i - 1] + img[i + 1] + img[i - kW] + img[i + kW]) / 4);
        acc += static_cast<std::uint32_t>(gx * gx + gy * gy) >> 8;
      }
  }
  return acc + tmp[kW + 1];
}

class Viewer {
 public:
  Viewer(int port, bool reads) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    if (!reads) {
      int small = 4096;
      setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &small, sizeof small);
    }
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) return;
    const std::string req = "GET /stream.mjpg HTTP/1.1\r\nHost: x\r\n\r\n";
    (void)!write(fd_, req.data(), req.size());
    if (reads)
      thread_ = std::thread([this] {
        char buf[65536];
        while (!stop_) {
          pollfd p{fd_, POLLIN, 0};
          if (poll(&p, 1, 100) > 0 && read(fd_, buf, sizeof buf) <= 0) break;
        }
      });
  }
  ~Viewer() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
    close(fd_);
  }

 private:
  int fd_ = -1;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

void runLoop(benchmark::State& state, int viewers, bool reading) {
  tf::LiveViewConfig config;
  config.bind_address = "127.0.0.1";
  config.port = 0;
  config.stream_fps = 15;
  config.stream_width = 640;
  config.max_width = kW;
  config.max_height = kH;
  config.max_streams = 8;
  config.write_timeout_s = 30;  // keep the stuck viewer stuck for the whole run
  core::CameraIntrinsics K;
  tf::LiveView view(config, K, "");
  std::string error;
  if (!view.start(error)) {
    state.SkipWithError(error.c_str());
    return;
  }
  std::vector<std::unique_ptr<Viewer>> clients;
  for (int i = 0; i < viewers; ++i)
    clients.push_back(std::make_unique<Viewer>(view.port(), reading));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));

  std::vector<std::uint8_t> img(kW * kH), tmp(kW * kH);
  tagtruth::hal::Frame f;
  f.pixels = img.data();
  f.width = kW;
  f.height = kH;
  f.stride = kW;
  core::AttitudeSample s;
  core::DetectionSet d;
  std::uint64_t seq = 0;
  for (auto _ : state) {
    ++seq;
    for (int i = 0; i < kW * kH; i += 7) img[i] = static_cast<std::uint8_t>(i + seq);
    benchmark::DoNotOptimize(detectionStandIn(img, tmp));
    f.sequence = seq;
    f.capture_time_ns = tagtruth::posix::monotonicNs();
    s.sequence = seq;
    s.attitude.roll = 0.01 * static_cast<double>(seq);
    view.offer(f, s, d);
  }
  state.counters["loop_fps"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["viewers"] = view.streamViewers();
  clients.clear();
  view.stop();
}

void BM_LoopWithViewers(benchmark::State& state) {
  runLoop(state, static_cast<int>(state.range(0)), true);
}
void BM_LoopWithStuckViewer(benchmark::State& state) {
  runLoop(state, 1, false);
}

BENCHMARK(BM_LoopWithViewers)
    ->Arg(0)
    ->Arg(1)
    ->Arg(5)
    ->UseRealTime()
    ->MinTime(3.0)
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_LoopWithStuckViewer)->UseRealTime()->MinTime(3.0)->Unit(benchmark::kMillisecond);

// Prints the frame-rate ratios against the no-viewer run after the table.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      auto it = r.counters.find("loop_fps");
      if (it != r.counters.end())
        fps_.emplace_back(r.benchmark_name(), static_cast<double>(it->second));
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    if (fps_.empty()) return;
    const double base = fps_.front().second;
    std::printf("\nloop frame rate relative to %s (%.1f fps):\n", fps_.front().first.c_str(), base);
    for (const auto& [name, fps] : fps_)
      std::printf("  %-45s %8.1f fps  ratio %.3f\n", name.c_str(), fps, fps / base);
  }

 private:
  std::vector<std::pair<std::string, double>> fps_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
