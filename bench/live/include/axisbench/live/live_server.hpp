#pragma once
// The live view (`--live [ADDR:]PORT`): a session watched, and stopped, from a
// browser. One HTTP + WebSocket server (Boost.Beast) on a HelperThread of its own:
//
//   GET  /             the page (HTML, JS and CSS built into the binary), with this session's
//                      stop token embedded; its plots are drawn by dygraphs, below
//   GET  /lib/dygraphs/dygraph.min.js, .css   Debian's libjs-dygraphs as installed
//                      (/usr/share/javascript/dygraphs): nothing is fetched from anywhere else
//   GET  /api/status   the latest row as JSON (the live line's fields), the monitors against
//                      their limits, the state timeline, the live view's counters
//   GET  /api/session  session.json as it stands (written atomically by the session)
//   WS   /api/stream   rows decimated to ?rate=HZ (default 50) on session time, the last
//                      history_s seconds first, then live; as JSON batches (?format=json, the
//                      default) or in the compact binary form (?format=binary, below)
//   POST /api/stop     header X-Axisbench-Token: the token; the first request is what the
//                      first SIGINT does (spool down), the second what the second does (zero at
//                      once): it is OperatorSignals::request_stop, the signal handlers' path
//
// Everything else is 404 (unknown path) or 405 (a known path, another method). Nothing served
// can arm, change gains or start motors: the one thing that reaches the session is a stop.
// A wrong or missing token is 403 and counted. Against DNS rebinding, every request's Host must
// name this server by an IP literal, "localhost" or this machine's name (with our port), and a
// stop's or a stream's Origin, when the browser sends one, must be that same host (a page of
// another site can neither stop nor watch the session). A request with two Host or two Origin
// headers is 400: which one is meant is ambiguous.
//
// STOP cannot be locked out by held connections: viewers are capped below max_connections
// (max_stream_clients; a newer viewer closes the oldest), and at the connection cap a newcomer
// closes the oldest HTTP connection, so a stop always finds a slot.
//
// The loop is never delayed: it hands rows to a LiveRing (lock-free, fixed size, drops and counts
// when full) and nothing else. This thread drains the ring every drain_interval_s, and each
// client gets what it asked for only as fast as it reads: a client whose unsent data exceeds
// client_queue_bytes loses the new batch (its rows counted as dropped; the next batch it gets
// says how many).
//
// The binary form (?format=binary): a first text message describes it,
//   {"format":"binary","version":1,"header_bytes":24,"row_bytes":144,"fields":[...],"states":[...]}
// then each batch is one binary message, every integer and number little-endian:
//   offset 0   "AXR1" (4 bytes)
//          4   u32  rows in this message
//          8   u64  rows dropped for this client so far (as "dropped" in the JSON form)
//         16   u64  rows the ring dropped so far ("ring_dropped")
//         24   the rows, row_bytes each: u64 step, u8 state (an index into "states"), u8 flags
//              (bit 0: u_sat), 6 zero bytes, then one IEEE-754 f64 per name of "fields", in its
//              order (NaN where the JSON form has null)
// Every row starts on an 8-byte boundary, so a Float64Array can view a message's numbers; a row
// is 144 bytes against ~360 as JSON, and its numbers are the loop's doubles bit for bit (as are
// the JSON form's, written shortest-round-trip; session.csv rounds to 9 digits).

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/session/operator_signals.hpp"
#include "axisbench/session/session_watcher.hpp"

namespace axisbench::bench {

struct LiveEndpoint {
  std::string address = "127.0.0.1";
  std::uint16_t port = 8765;
};

/// Parses `--live`'s "[ADDR:]PORT" ("8000", "127.0.0.1:8000", "0.0.0.0:8000", "[::1]:8000",
/// "localhost:8000"); an empty text is the default 127.0.0.1:8765. The address must be an IP
/// literal or localhost; the port 1..65535. Throws std::invalid_argument saying what is wrong
/// (the message names `option`: "--live", or "--serve" for report --serve).
LiveEndpoint parse_live_endpoint(const std::string& spec, std::string_view option = "--live");

struct LiveOptions {
  LiveEndpoint endpoint;             ///< port 0: any free port (tests); see LiveServer::port()
  std::size_t ring_capacity = 8192;  ///< rows between the loop and this thread
  double history_s = 10.0;           ///< session time replayed to a client that connects
  std::size_t client_queue_bytes = 4u << 20;  ///< unsent data a client may have before drops
  /// At the cap the oldest HTTP connection (one waiting for a request first, else one still
  /// being answered) is closed for a newcomer (counted as evicted); with no HTTP connection left
  /// to close, the newcomer is closed at once (counted as refused).
  int max_connections = 64;
  /// WebSocket viewers of /api/stream at most; 0: max_connections - kStopReserve (56). The rest of
  /// max_connections is never a viewer, so the page, /api/status and STOP always find a slot.
  /// A viewer beyond the cap closes the oldest one (counted as stream_evicted). Must be in
  /// [1, max_connections - 1]; the constructor refuses anything else.
  int max_stream_clients = 0;
  static constexpr int kStopReserve = 8;
  double default_rate_hz = 50.0;  ///< WS rows per second of session time, unless ?rate=
  double drain_interval_s = 0.02;
  std::string token;  ///< the stop token; empty: 128 random bits from std::random_device
  /// Where Debian's libjs-dygraphs put its files. A live session's server reads dygraph.min.js
  /// and dygraph.min.css from here when it starts (a missing or unreadable one is refused then,
  /// naming the file and the package); `report --serve` needs neither.
  std::filesystem::path plot_library_dir = "/usr/share/javascript/dygraphs";
  /// Non-empty: `report --serve`, these finished sessions' folders read-only (report_server.hpp)
  /// instead of a session: no stream, no status, nothing to stop.
  std::vector<std::filesystem::path> report_dirs;
};

/// Counters of the live view (each read atomically; a snapshot, not one instant).
struct LiveCounters {
  std::uint64_t rows_pushed = 0;          ///< rows the loop put into the ring
  std::uint64_t ring_dropped = 0;         ///< rows the loop found the ring full for
  std::uint64_t rows_seen = 0;            ///< rows this thread took out of the ring
  std::uint64_t client_rows_sent = 0;     ///< rows queued to clients, summed over clients
  std::uint64_t client_rows_dropped = 0;  ///< rows a slow client could not take, summed
  std::uint64_t stream_clients = 0;       ///< WebSocket clients now
  std::uint64_t http_requests = 0;
  std::uint64_t stop_requests = 0;        ///< accepted stops, passed to OperatorSignals
  std::uint64_t stop_refused = 0;         ///< 403: no token or a wrong one, or a foreign Origin
  std::uint64_t host_refused = 0;         ///< 403: a Host that is not this server's (DNS rebinding)
  std::uint64_t origin_refused = 0;       ///< 403: a stop or a stream of another page's Origin
  std::uint64_t stream_evicted = 0;       ///< viewers closed for a newer one beyond the cap
  std::uint64_t not_found = 0;            ///< 404
  std::uint64_t bad_method = 0;           ///< 405
  std::uint64_t connections_refused = 0;  ///< beyond max_connections, no HTTP one to evict
  std::uint64_t connections_evicted = 0;  ///< HTTP connections closed for a newcomer
  std::uint64_t connections_open = 0;     ///< HTTP and WebSocket connections now (<= the cap)
  std::uint64_t bad_requests = 0;  ///< 400 malformed or a Host or Origin given twice, 431 headers
                                   ///< too long; then closed
};

class LiveServer final : public SessionWatcher {
 public:
  /// Reads the plotting library and listens (so a missing libjs-dygraphs, a port in use or an
  /// address not of this machine is refused here, before any session starts:
  /// std::invalid_argument naming the file or the endpoint and the reason) and starts the
  /// server thread. `signals` outlives the server; a stop request is all it is used for.
  LiveServer(const LiveOptions& options, OperatorSignals& signals);
  /// Stops serving and joins the thread.
  ~LiveServer() override;
  LiveServer(const LiveServer&) = delete;
  LiveServer& operator=(const LiveServer&) = delete;

  std::uint16_t port() const;
  const std::string& token() const;
  /// "http://ADDR:PORT/" (an IPv6 address in brackets).
  std::string url() const;
  LiveCounters counters() const;

  // SessionWatcher: the ring (loop side), and the session's folder and limits.
  RowSink& row_sink() override;
  void session_started(const std::filesystem::path& dir, const Config& config) override;
  void session_finished() override;
  nlohmann::json counters_json() const override;
  void trials_planned(const nlohmann::json& trials) override;
  /// Loop side: into a lock-free queue of its own (a full one drops and counts the change).
  void trial_running(int index, double t_s) noexcept override;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// The page served at GET / with `token` in it.
std::string live_page(const std::string& token);

/// What `report --serve` answers for `path` (report_server.cpp).
struct ReportAnswer {
  int status = 200;
  std::string content_type;
  std::string body;
  std::string download_name;  ///< non-empty: sent as an attachment of that name (the CSV)
};
ReportAnswer report_answer(const std::vector<std::filesystem::path>& dirs, std::string_view path);

}  // namespace axisbench::bench
