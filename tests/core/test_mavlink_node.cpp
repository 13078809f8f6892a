// Our hand-made MAVLink v2 stream, decoded by an independent implementation: the npm
// package node-mavlink 2.3.0 (tests/node). 20,000 messages with random values (HEARTBEAT,
// SYSTEM_TIME, ATTITUDE, ATTITUDE_QUATERNION, TIMESYNC, ODOMETRY); at least 99.9 % must
// come back with a correct CRC and every field equal to what was sent.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "tagtruth/core/wire/mavlink.hpp"

namespace tagtruth::core {
namespace {

struct Sent {
  std::uint32_t msgid = 0;
  std::uint8_t seq = 0;
  std::vector<double> values;  // in the order of kFieldNames[msgid]
};

const std::vector<std::string>& fieldNames(std::uint32_t msgid) {
  static const std::vector<std::string> hb = {"custom_mode", "type", "autopilot", "base_mode",
                                              "system_status"};
  static const std::vector<std::string> att = {"time_boot_ms", "roll",       "pitch",   "yaw",
                                               "rollspeed",    "pitchspeed", "yawspeed"};
  static const std::vector<std::string> quat = {"time_boot_ms", "q1",         "q2",      "q3", "q4",
                                                "rollspeed",    "pitchspeed", "yawspeed"};
  static const std::vector<std::string> system_time = {"time_unix_usec", "time_boot_ms"};
  static const std::vector<std::string> timesync = {"tc1", "ts1", "target_system",
                                                    "target_component"};
  static const std::vector<std::string> odometry = [] {
    std::vector<std::string> n = {"time_usec", "x", "y", "z"};
    for (int i = 0; i < 4; ++i) n.push_back("q_" + std::to_string(i));
    for (const char* f : {"vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed"}) n.push_back(f);
    for (int i = 0; i < kMavlinkCovarianceSize; ++i)
      n.push_back("pose_covariance_" + std::to_string(i));
    for (int i = 0; i < kMavlinkCovarianceSize; ++i)
      n.push_back("velocity_covariance_" + std::to_string(i));
    for (const char* f :
         {"frame_id", "child_frame_id", "reset_counter", "estimator_type", "quality"})
      n.push_back(f);
    return n;
  }();
  switch (msgid) {
    case 0:
      return hb;
    case 2:
      return system_time;
    case 30:
      return att;
    case 111:
      return timesync;
    case 331:
      return odometry;
    default:
      return quat;
  }
}

// Value of "key": in a flat JSON line (our decoder script prints numbers only).
bool jsonNumber(const std::string& line, const std::string& key, double& out) {
  const std::string k = "\"" + key + "\":";
  const std::size_t at = line.find(k);
  if (at == std::string::npos) return false;
  const char* p = line.c_str() + at + k.size();
  if (*p == '"') ++p;  // 64-bit integers come as strings of digits (exact)
  char* end = nullptr;
  out = std::strtod(p, &end);
  return end != p;
}

std::string runCommand(const std::string& cmd, int& status) {
  std::string out;
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) {
    status = -1;
    return out;
  }
  char buf[8192];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  status = ::pclose(p);
  return out;
}

TEST(MavlinkNode, NodeMavlinkDecodesOurStreamFieldForField) {
  const std::filesystem::path node_dir =
      std::filesystem::path(TAGTRUTH_SOURCE_DIR) / "tests" / "node";
  int status = 0;
  runCommand("command -v node >/dev/null 2>&1", status);
  ASSERT_EQ(status, 0) << "node (Node.js) is not installed: run scripts/setup.sh";
  ASSERT_TRUE(std::filesystem::exists(node_dir / "node_modules" / "node-mavlink" / "package.json"))
      << "node-mavlink is not installed: run `npm ci --prefix tests/node` (scripts/test.sh does)";

  std::mt19937 rng(4242);
  std::uniform_real_distribution<float> angle(-3.14159f, 3.14159f);
  std::uniform_real_distribution<float> rate(-20.0f, 20.0f);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  MavlinkEncoder enc(17, 197);
  std::vector<Sent> sent;
  std::vector<std::uint8_t> stream;
  std::array<std::uint8_t, kMavlinkMaxFrame> frame{};
  constexpr int kMessages = 20'000;
  for (int i = 0; i < kMessages; ++i) {
    Sent s;
    s.seq = enc.nextSequence();
    // Every 10th message has zero rates, so its payload is truncated on the wire.
    const bool zeros = rng() % 10 == 0;
    std::size_t n = 0;
    const int kinds[] = {30, 31, 331, 30, 31, 331, 111, 2};
    const int kind = i % 25 == 0 ? 0 : kinds[i % 8];
    if (kind == 2) {
      MavlinkSystemTime m;
      m.time_unix_usec =
          (static_cast<std::uint64_t>(rng()) << 20) ^ rng();  // < 2^53: exact in JSON
      m.time_boot_ms = static_cast<std::uint32_t>(rng());
      s.msgid = 2;
      s.values = {double(m.time_unix_usec), double(m.time_boot_ms)};
      n = enc.encode(m, frame);
    } else if (kind == 111) {
      MavlinkTimesync m;
      m.tc1 =
          zeros ? 0 : static_cast<std::int64_t>((static_cast<std::uint64_t>(rng()) << 20) ^ rng());
      m.ts1 = -static_cast<std::int64_t>((static_cast<std::uint64_t>(rng()) << 20) ^ rng());
      m.target_system = static_cast<std::uint8_t>(rng());
      m.target_component = zeros ? 0 : static_cast<std::uint8_t>(rng());
      s.msgid = 111;
      s.values = {double(m.tc1), double(m.ts1), double(m.target_system),
                  double(m.target_component)};
      n = enc.encode(m, frame);
    } else if (kind == 331) {
      MavlinkOdometry m;
      m.time_usec = (static_cast<std::uint64_t>(rng()) << 20) ^ rng();
      m.x = unit(rng);
      m.y = unit(rng);
      m.z = unit(rng);
      for (float& q : m.q) q = unit(rng);
      m.vx = rate(rng);
      m.vy = rate(rng);
      m.vz = rate(rng);
      m.rollspeed = rate(rng);
      m.pitchspeed = rate(rng);
      m.yawspeed = rate(rng);
      for (float& c : m.pose_covariance) c = unit(rng);
      for (float& c : m.velocity_covariance) c = unit(rng);
      m.frame_id = static_cast<std::uint8_t>(rng() % 30);
      m.child_frame_id = static_cast<std::uint8_t>(rng() % 30);
      m.reset_counter = static_cast<std::uint8_t>(rng());
      m.estimator_type = static_cast<std::uint8_t>(rng() % 9);
      m.quality = zeros ? 0 : static_cast<std::int8_t>(static_cast<int>(rng() % 201) - 100);
      s.msgid = 331;
      s.values = {double(m.time_usec),
                  m.x,
                  m.y,
                  m.z,
                  m.q[0],
                  m.q[1],
                  m.q[2],
                  m.q[3],
                  m.vx,
                  m.vy,
                  m.vz,
                  m.rollspeed,
                  m.pitchspeed,
                  m.yawspeed};
      for (const float c : m.pose_covariance) s.values.push_back(c);
      for (const float c : m.velocity_covariance) s.values.push_back(c);
      for (const int v : {int{m.frame_id}, int{m.child_frame_id}, int{m.reset_counter},
                          int{m.estimator_type}, int{m.quality}})
        s.values.push_back(v);
      n = enc.encode(m, frame);
    } else if (kind == 0) {
      MavlinkHeartbeat m;
      m.custom_mode = static_cast<std::uint32_t>(rng());
      m.type = static_cast<std::uint8_t>(rng() % 40);
      m.autopilot = static_cast<std::uint8_t>(rng() % 20);
      m.base_mode = static_cast<std::uint8_t>(rng());
      m.system_status = static_cast<std::uint8_t>(rng() % 9);
      s.msgid = 0;
      s.values = {double(m.custom_mode), double(m.type), double(m.autopilot), double(m.base_mode),
                  double(m.system_status)};
      n = enc.encode(m, frame);
    } else if (kind == 30) {
      MavlinkAttitude m;
      m.time_boot_ms = static_cast<std::uint32_t>(rng());
      m.roll = angle(rng);
      m.pitch = angle(rng) / 2;
      m.yaw = angle(rng);
      m.rollspeed = zeros ? 0.0f : rate(rng);
      m.pitchspeed = zeros ? 0.0f : rate(rng);
      m.yawspeed = zeros ? 0.0f : rate(rng);
      s.msgid = 30;
      s.values = {double(m.time_boot_ms), m.roll,    m.pitch, m.yaw, m.rollspeed,
                  m.pitchspeed,           m.yawspeed};
      n = enc.encode(m, frame);
    } else {
      MavlinkAttitudeQuaternion m;
      m.time_boot_ms = static_cast<std::uint32_t>(rng());
      m.q1 = unit(rng);
      m.q2 = unit(rng);
      m.q3 = unit(rng);
      m.q4 = unit(rng);
      m.rollspeed = zeros ? 0.0f : rate(rng);
      m.pitchspeed = zeros ? 0.0f : rate(rng);
      m.yawspeed = zeros ? 0.0f : rate(rng);
      s.msgid = 31;
      s.values = {double(m.time_boot_ms), m.q1,      m.q2, m.q3, m.q4, m.rollspeed,
                  m.pitchspeed,           m.yawspeed};
      n = enc.encode(m, frame);
    }
    ASSERT_GT(n, 0u);
    stream.insert(stream.end(), frame.begin(), frame.begin() + static_cast<long>(n));
    sent.push_back(s);
  }
  const std::filesystem::path file = std::filesystem::temp_directory_path() /
                                     ("tagtruth_mavlink_" + std::to_string(::getpid()) + ".bin");
  {
    std::ofstream f(file, std::ios::binary);
    f.write(reinterpret_cast<const char*>(stream.data()),
            static_cast<std::streamsize>(stream.size()));
  }
  const std::string out = runCommand(
      "node " + (node_dir / "decode_mavlink.cjs").string() + " " + file.string(), status);
  std::filesystem::remove(file);
  ASSERT_EQ(status, 0) << out.substr(0, 2000);

  std::size_t next = 0;  // decoded packets must come in order; lost ones are skipped over
  int matched = 0;
  int mismatched = 0;
  double packets = -1, crc_errors = -1;
  std::size_t pos = 0;
  while (pos < out.size()) {
    std::size_t eol = out.find('\n', pos);
    if (eol == std::string::npos) eol = out.size();
    const std::string line = out.substr(pos, eol - pos);
    pos = eol + 1;
    if (line.find("\"summary\"") != std::string::npos) {
      jsonNumber(line, "packets", packets);
      jsonNumber(line, "crc_errors", crc_errors);
      continue;
    }
    double msgid = -1, seq = -1, sysid = -1, compid = -1, magic = -1;
    ASSERT_TRUE(jsonNumber(line, "msgid", msgid) && jsonNumber(line, "seq", seq) &&
                jsonNumber(line, "sysid", sysid) && jsonNumber(line, "compid", compid) &&
                jsonNumber(line, "magic", magic))
        << line;
    while (next < sent.size() && (sent[next].msgid != msgid || sent[next].seq != seq)) ++next;
    ASSERT_LT(next, sent.size()) << "decoded a packet we did not send: " << line;
    const Sent& s = sent[next++];
    bool equal = magic == 0xFD && sysid == 17 && compid == 197;
    const auto& names = fieldNames(s.msgid);
    for (std::size_t k = 0; k < names.size(); ++k) {
      double v = 0;
      if (!jsonNumber(line, names[k], v)) {
        equal = false;
        break;
      }
      // float32 values round-trip exactly through JSON; allow one float ulp anyway.
      if (std::fabs(v - s.values[k]) > std::fabs(s.values[k]) * 1.2e-7) equal = false;
    }
    if (equal) {
      ++matched;
    } else if (++mismatched <= 5) {
      ADD_FAILURE() << "fields differ for message " << next - 1 << ": " << line;
    }
  }
  const double fraction = static_cast<double>(matched) / kMessages;
  std::printf(
      "node-mavlink 2.3.0 decoded %d of %d messages (%.3f %%) with correct CRC and "
      "fields; %d mismatched; decoder reports %g packets, %g CRC errors\n",
      matched, kMessages, 100.0 * fraction, mismatched, packets, crc_errors);
  EXPECT_GE(fraction, 0.999);
  EXPECT_EQ(crc_errors, 0);
  EXPECT_EQ(mismatched, 0);
}

}  // namespace
}  // namespace tagtruth::core
