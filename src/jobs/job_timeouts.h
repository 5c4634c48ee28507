#pragma once
// Every wait a job makes on a device, in one place. The policy: nothing a job asks of a device waits without
// a bound, so a dropped link ends the job with a clear error (and a stop) instead of a hang:
// - one request and its reply (configure, set an output, read a pose, start or stop a stream, start a move)
//   gets kDeviceRequest: far above a healthy device's milliseconds, short enough for an operator to wait;
// - a stop gets kDeviceStop, less than a request: it is sent when something already went wrong, often over
//   the link that failed, and every device is stopped in turn (cell_devices.cc);
// - a move gets twice its planned duration plus kMoveMarginS (acceleration, settling, the controller's
//   in-position check, a slower real drive);
// - waits for data that a healthy device sends continuously are short: the next pose sample of the 250 Hz
//   stream (kFreshPoseSample after a pass, kPoseSampleForFrame for a frame's stamp, where a late sample only
//   drops that profile) and one poll for a streamed frame (kFramePoll, so cancel and link loss are seen);
// - homing an axis that must be homed before its next move (the re-home rule of drivers/axis.h) gets
//   kAxisHoming: up to a turn of the table (or the stage's travel) at a drive's slow homing speed;
// - a software-triggered frame gets kTriggeredFrame per trigger (exposure, transfer of a full frame over
//   GigE, and the driver's own frame deadline), retried when a frame is lost on the way.
// The device supervisor's and job runner's own ticks are intervals, not device waits, and stay beside their
// loops (device_supervisor.cc, job_runner.cc). The drivers bound their own transports (heartbeats, socket
// deadlines) below these.
#include <chrono>

namespace scancell::jobs {

inline constexpr std::chrono::milliseconds kDeviceRequest{3000};
inline constexpr std::chrono::milliseconds kDeviceStop{1500};
inline constexpr double kMoveMarginS = 10.0;
inline constexpr std::chrono::milliseconds kFreshPoseSample{1000};
inline constexpr std::chrono::milliseconds kPoseSampleForFrame{500};
inline constexpr std::chrono::milliseconds kFramePoll{100};
inline constexpr std::chrono::milliseconds kTriggeredFrame{1500};
inline constexpr std::chrono::milliseconds kAxisHoming{120000};

}  // namespace scancell::jobs
