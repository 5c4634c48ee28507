#pragma once
// Is the camera still there? A GigE Vision READREG of the Control Channel Privilege register sent from a
// socket of our own, as a monitor application does (GigE Vision 2.0 §7.4.1: any application may read a
// device's registers; only the controlling one may write). Aravis' own read of the same register waits out
// its fixed GVCP timeout and retries (0.5 s × 5 in 0.8.26, not settable through its API) before a pulled
// camera is known; this probe asks with a short deadline of its own.
//
// Hand-written, and small, because Aravis exposes no register read with a caller's timeout: one 12-byte
// command and its 12-byte acknowledgement (gige-camera.md; the GVCP header as in arvgvcpprivate.h).

#include <array>
#include <chrono>
#include <cstdint>
#include <span>
#include <string>

namespace scancell::drivers::aravis {

enum class ProbeAnswer {
  answered,     // a READREG acknowledgement for our request came back
  silent,       // nothing came within the tries (the camera is gone, or does not answer monitors)
  unavailable,  // no socket could be made or used here: the probe says nothing about the camera
};

struct GvcpMonitorProbeOptions {
  std::chrono::milliseconds per_try{150};
  int tries = 3;
};

// Asks the camera at `address` (IPv4, dotted) on GVCP's port 3956.
ProbeAnswer probe_camera(const std::string& address, const GvcpMonitorProbeOptions& options = {});

// The command and the check of its acknowledgement, for the tests.
std::array<std::uint8_t, 12> read_register_command(std::uint16_t request_id, std::uint32_t address);
bool is_read_register_ack(std::span<const std::uint8_t> packet, std::uint16_t request_id);

}  // namespace scancell::drivers::aravis
