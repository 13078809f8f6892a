// One [[outputs]] entry of the configuration file (DESIGN.md "Interfaces users see").
//
// The configuration parser fills a std::vector<OutputConfig>; OutputSet::open() checks
// the values (destination syntax, baud, divider, ids) and names the entry's line in
// every message, so a bad output is reported where the user wrote it.
#pragma once

#include <cstdint>
#include <string>

namespace tagtruth::firmware {

// What a MAVLink output sends (`messages = [...]`; docs/telemetry.md "MAVLink v2"), as bits.
enum MavlinkMessageBits : std::uint32_t {
  kSendHeartbeat = 1u << 0,           // "heartbeat", 1 Hz
  kSendSystemTime = 1u << 1,          // "system_time", 1 Hz
  kSendAttitude = 1u << 2,            // "attitude", every frame (/ rate_divider)
  kSendAttitudeQuaternion = 1u << 3,  // "attitude_quaternion", every frame
  kSendOdometry = 1u << 4,            // "odometry", every frame once the filter has a state
  kAnswerTimesync = 1u << 5,          // "timesync": answer TIMESYNC requests (UDP)
};
inline constexpr std::uint32_t kDefaultMavlinkMessages = kSendHeartbeat | kSendSystemTime |
                                                         kSendAttitude | kSendAttitudeQuaternion |
                                                         kSendOdometry | kAnswerTimesync;
struct MavlinkMessageName {
  const char* name;
  std::uint32_t bit;
};
inline constexpr MavlinkMessageName kMavlinkMessageNames[] = {
    {"heartbeat", kSendHeartbeat}, {"system_time", kSendSystemTime},
    {"attitude", kSendAttitude},   {"attitude_quaternion", kSendAttitudeQuaternion},
    {"odometry", kSendOdometry},   {"timesync", kAnswerTimesync},
};

struct OutputConfig {
  std::string kind;    // "udp" | "serial"
  std::string format;  // "native" | "mavlink"
  // udp: "host:port", "[v6addr]:port" or "group:port" for a multicast group;
  // an empty destination takes the format's default (native 127.0.0.1:47800,
  // mavlink 127.0.0.1:14550). serial: the device path, e.g. "/dev/ttyUSB0".
  std::string destination;
  int baud = 115200;      // serial only
  int rate_divider = 1;   // send every Nth frame (1 = every frame)
  int ttl = 1;            // multicast hop limit (udp only)
  std::string interface;  // multicast interface name, e.g. "eth0" (udp only; "" = default)
  int system_id = 1;      // MAVLink system id (1..255)
  int component_id =
      197;  // MAVLink component id (1..255; 197 = MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
  std::uint32_t messages = kDefaultMavlinkMessages;  // MAVLink only: MavlinkMessageBits
  int packet_version = 1;                            // native only: 1 (208 bytes) or 2 (280 bytes)
  int line = 0;  // configuration line of the entry, for messages (0 = unknown)
};

// Default UDP ports (DESIGN.md): our native packet and MAVLink's ground-station port.
inline constexpr int kNativeDefaultPort = 47800;
inline constexpr int kMavlinkDefaultPort = 14550;

}  // namespace tagtruth::firmware
