// Where OutputSet gets the link of each [[outputs]] entry.
//
// OutputSet encodes, paces and counts; it never builds a platform object (STYLE.md "The
// composition root is one file"). The program hands it the platform's links
// (app/output_links.hpp: UDP sockets and ttys); the unit tests hand it in-memory fakes
// (tests/support/fake_links.hpp). create*() only validates and allocates: OutputSet opens
// each link itself with reopen(), and retries that with backoff while it fails.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

#include "outputs/output_config.hpp"
#include "tagtruth/hal/datagram_link.hpp"
#include "tagtruth/hal/serial_link.hpp"

namespace tagtruth::firmware {

// A datagram link and how the statistics and messages name its destination.
struct UdpOutputLink {
  std::unique_ptr<hal::DatagramLink> link;  // nullptr: the entry is bad, see the error
  std::string address;                      // the destination as resolved, "127.0.0.1:47800"
  bool multicast = false;                   // the destination is a multicast group
};

class OutputLinks {
 public:
  virtual ~OutputLinks() = default;

  // A UDP link to `destination` ("host:port", "[v6addr]:port", or "host" with
  // default_port), with the entry's ttl and interface. On a bad destination or option
  // returns no link and sets `error` to a message saying what is wrong (OutputSet
  // prefixes the entry and its line).
  [[nodiscard]] virtual UdpOutputLink createUdp(const OutputConfig& config,
                                                std::string_view destination, int default_port,
                                                std::string& error) = 0;

  // A serial link on config.destination at config.baud, with a transmit buffer of
  // tx_capacity bytes. nullptr and a message on a bad baud rate.
  [[nodiscard]] virtual std::unique_ptr<hal::SerialLink> createSerial(const OutputConfig& config,
                                                                      std::size_t tx_capacity,
                                                                      std::string& error) = 0;
};

}  // namespace tagtruth::firmware
