#pragma once
// The exit statuses of `axisbench` and `plant-emulator`, in one place.

namespace axisbench::bench {

inline constexpr int kExitOk = 0;
inline constexpr int kExitInternal = 1;  ///< an unexpected error
inline constexpr int kExitConfig = 2;    ///< bad command line, config key, profile or fault spec
inline constexpr int kExitAborted = 3;   ///< the session aborted (reason in session.json)
/// A pre-arm check refused the session, its SocketCAN interface is missing, down, not CAN or at
/// another bitrate than can.bitrate (refused before the session folder is made), or the
/// interface is held by another session.
inline constexpr int kExitPreArm = 4;
inline constexpr int kExitNode = 5;  ///< nodes/param: a node did not answer, refused a request or
                                     ///< kept another value than the one set

}  // namespace axisbench::bench
