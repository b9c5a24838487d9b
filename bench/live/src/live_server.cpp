#include "axisbench/live/live_server.hpp"

#include <unistd.h>

#include <array>
#include <atomic>
#include <bit>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <deque>
#include <fstream>
#include <functional>
#include <future>
#include <list>
#include <optional>
#include <random>
#include <sstream>
#include <utility>  // before Asio: Boost 1.74's awaitable.hpp uses std::exchange
#include <vector>

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/lockfree/spsc_queue.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/live/live_ring.hpp"
#include "axisbench/platform/files.hpp"
#include "axisbench/platform/threads.hpp"
#include "axisbench/record/recorder.hpp"

namespace axisbench::bench {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using Tcp = asio::ip::tcp;

namespace {

constexpr std::size_t kHeaderLimit = 8 * 1024;  // a request's headers; beyond: 431 and closed
constexpr std::size_t kBodyLimit = 4 * 1024;    // nothing served needs a body
constexpr auto kReadTimeout = std::chrono::seconds(10);
constexpr double kMinRateHz = 0.1, kMaxRateHz = 100000.0;

std::uint16_t parse_port(const std::string& text, const std::string& spec, std::string_view option,
                         bool allow_zero) {
  unsigned value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (text.empty() || ec != std::errc() || end != text.data() + text.size() || value > 65535 ||
      (value == 0 && !allow_zero)) {
    throw std::invalid_argument(fmt::format(
        "{} '{}': port '{}' is not a number in [1, 65535] (give [ADDR:]PORT)", option, spec, text));
  }
  return static_cast<std::uint16_t>(value);
}

// A row as JSON, its numbers as fmt writes them (shortest round trip: the values of
// session.csv); a non-finite number is null, as JSON has no NaN.
void append_number(std::string& out, double v) {
  if (std::isfinite(v)) {
    fmt::format_to(std::back_inserter(out), "{}", v);
  } else {
    out += "null";
  }
}

// The numbers of a streamed row besides step, state and u_sat, in the order of both forms (the
// JSON keys, the binary form's "fields").
constexpr std::size_t kStreamFields = 16;
std::array<std::pair<const char*, double>, kStreamFields> stream_fields(const SessionRow& r) {
  return {{{"t_s", r.t_s},
           {"target_rad", r.target_rad},
           {"ref_angle_rad", r.ref_angle_rad},
           {"est_angle_rad", r.est_angle_rad},
           {"meas_angle_rad", r.meas_angle_rad},
           {"true_angle_rad", r.true_angle_rad},
           {"err_est_rad", r.err_est_rad},
           {"err_meas_rad", r.err_meas_rad},
           {"u_ref_nm", r.u_ref_nm},
           {"u_cmd_nm", r.u_cmd_nm},
           {"dist_est_nm", r.dist_est_nm},
           {"true_dist_nm", r.true_dist_nm},
           {"loop_late_us", r.loop_late_us},
           {"imu_age_us", r.imu_age_us},
           {"imu_rate_hz", r.imu_rate_hz},
           {"esc_rate_hz", r.esc_rate_hz}}};
}

std::string row_json(const SessionRow& r) {
  std::string s;
  s.reserve(420);
  fmt::format_to(std::back_inserter(s), "{{\"step\":{},\"state\":\"{}\"", r.step,
                 state_name(r.state));
  for (const auto& [name, value] : stream_fields(r)) {
    s += ",\"";
    s += name;
    s += "\":";
    append_number(s, value);
  }
  s += r.u_sat ? ",\"u_sat\":true}" : ",\"u_sat\":false}";
  return s;
}

// The binary form (live_server.hpp gives the layout).
constexpr std::size_t kBinaryHeaderBytes = 24;
constexpr std::size_t kBinaryRowBytes = 16 + 8 * kStreamFields;

// Writes `v`'s low `bytes` bytes at `at`, least significant first, whatever this machine's order.
void put_le(std::string& out, std::size_t at, std::uint64_t v, int bytes) {
  for (int i = 0; i < bytes; ++i)
    out[at + static_cast<std::size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xffu);
}

void append_row_binary(std::string& out, const SessionRow& r) {
  const std::size_t at = out.size();
  out.resize(at + kBinaryRowBytes, '\0');
  put_le(out, at, r.step, 8);
  put_le(out, at + 8, static_cast<std::uint64_t>(r.state), 1);
  put_le(out, at + 9, r.u_sat ? 1u : 0u, 1);
  std::size_t field = at + 16;
  for (const auto& [name, value] : stream_fields(r)) {
    put_le(out, field, std::bit_cast<std::uint64_t>(value), 8);
    field += 8;
  }
}

// The text message a binary client gets first: what the binary messages after it hold.
std::string binary_schema() {
  nlohmann::json fields = nlohmann::json::array();
  for (const auto& [name, value] : stream_fields(SessionRow{})) fields.push_back(name);
  nlohmann::json states = nlohmann::json::array();
  for (int s = 0; s <= static_cast<int>(kLastSessionState); ++s)
    states.push_back(state_name(static_cast<SessionState>(s)));
  return nlohmann::json{
      {"format", "binary"},           {"version", 1},     {"header_bytes", kBinaryHeaderBytes},
      {"row_bytes", kBinaryRowBytes}, {"fields", fields}, {"states", states}}
      .dump();
}

enum class StreamForm { kJson, kBinary };

// The plotting library's files as the page asks for them, and where Debian installs them.
struct PlotFile {
  const char* path;  ///< what GET asks for
  const char* file;  ///< in LiveOptions::plot_library_dir
  const char* content_type;
};
constexpr PlotFile kPlotFiles[] = {
    {"/lib/dygraphs/dygraph.min.js", "dygraph.min.js", "text/javascript; charset=utf-8"},
    {"/lib/dygraphs/dygraph.min.css", "dygraph.min.css", "text/css; charset=utf-8"}};

std::string read_plot_file(const std::filesystem::path& dir, const char* file) {
  const auto path = dir / file;
  std::string text = read_whole_file(path).value_or("");
  if (text.empty()) {  // an empty file is a broken install, not a library
    throw std::invalid_argument(fmt::format(
        "--live: the page's plotting library {} cannot be read; it is Debian's libjs-dygraphs "
        "(apt-get install libjs-dygraphs, which scripts/setup.sh does)",
        path.string()));
  }
  return text;
}

std::string random_token() {
  std::random_device device;
  std::string token;
  for (int i = 0; i < 4; ++i) token += fmt::format("{:08x}", device());
  return token;
}

// Compares without an early exit, so the time taken says nothing of how much of a guess was
// right.
bool same_token(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    diff = static_cast<unsigned char>(diff | (a[i] ^ b[i]));
  return diff == 0;
}

std::string machine_name() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0) return {};
  return name;
}

// The query parameter `key` of a target ("/api/stream?rate=10"), or "".
std::string query_value(std::string_view target, std::string_view key) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view pair = rest.substr(0, amp);
    const auto eq = pair.find('=');
    if (pair.substr(0, eq) == key && eq != std::string_view::npos)
      return std::string(pair.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
  return {};
}

// LiveOptions::max_stream_clients, 0 resolved; one that leaves STOP no connection is refused.
int resolved_stream_cap(const LiveOptions& o) {
  const int cap = o.max_stream_clients != 0 ? o.max_stream_clients
                                            : o.max_connections - LiveOptions::kStopReserve;
  if (cap < 1 || cap >= o.max_connections)
    throw std::invalid_argument(fmt::format(
        "the live view's stream viewer cap {} must be in [1, max_connections - 1 = {}], so that "
        "STOP always finds a connection",
        cap, o.max_connections - 1));
  return cap;
}

nlohmann::json to_json(const LiveCounters& c) {
  return {{"rows_pushed", c.rows_pushed},
          {"ring_dropped", c.ring_dropped},
          {"rows_seen", c.rows_seen},
          {"client_rows_sent", c.client_rows_sent},
          {"client_rows_dropped", c.client_rows_dropped},
          {"http_requests", c.http_requests},
          {"stop_requests", c.stop_requests},
          {"stop_refused", c.stop_refused},
          {"host_refused", c.host_refused},
          {"origin_refused", c.origin_refused},
          {"stream_evicted", c.stream_evicted},
          {"not_found", c.not_found},
          {"bad_method", c.bad_method},
          {"connections_refused", c.connections_refused},
          {"connections_evicted", c.connections_evicted},
          {"connections_open", c.connections_open},
          {"bad_requests", c.bad_requests}};
}

}  // namespace

LiveEndpoint parse_live_endpoint(const std::string& spec, std::string_view option) {
  LiveEndpoint e;
  if (spec.empty()) return e;
  std::string address, port;
  if (spec.front() == '[') {
    const auto close = spec.find(']');
    if (close == std::string::npos || close + 1 >= spec.size() || spec[close + 1] != ':')
      throw std::invalid_argument(
          fmt::format("{} '{}': an IPv6 address is written [ADDR]:PORT", option, spec));
    address = spec.substr(1, close - 1);
    port = spec.substr(close + 2);
  } else if (const auto colon = spec.rfind(':'); colon != std::string::npos) {
    address = spec.substr(0, colon);
    port = spec.substr(colon + 1);
    if (address.find(':') != std::string::npos)
      throw std::invalid_argument(
          fmt::format("{} '{}': an IPv6 address is written [ADDR]:PORT", option, spec));
  } else {
    port = spec;
  }
  e.port = parse_port(port, spec, option, false);
  if (!address.empty()) {
    if (address == "localhost") address = "127.0.0.1";
    boost::system::error_code ec;
    const auto parsed = asio::ip::make_address(address, ec);
    if (ec)
      throw std::invalid_argument(fmt::format(
          "{} '{}': '{}' is not an IP address (give an IPv4 or [IPv6] literal, localhost, "
          "or 0.0.0.0 for every interface)",
          option, spec, address));
    e.address = parsed.to_string();
  }
  return e;
}

// ---------------------------------------------------------------------------------------------
// The server's state lives on its own thread: every member below the atomics is touched only by
// handlers run by `ioc`, which one thread runs. The loop reaches only `ring`; the caller's
// thread reaches the rest through asio::post.

class WsClient;
class HttpConnection;

struct LiveServer::Impl {
  Impl(const LiveOptions& o, OperatorSignals& s)
      : options(o),
        signals(s),
        token(o.token.empty() ? random_token() : o.token),
        ring(o.ring_capacity),
        batch(o.ring_capacity),
        stream_cap(resolved_stream_cap(o)),
        acceptor(ioc),
        drain_timer(ioc),
        work(asio::make_work_guard(ioc)) {
    if (o.report_dirs.empty()) {
      for (std::size_t i = 0; i < plot_bodies.size(); ++i)
        plot_bodies[i] = read_plot_file(o.plot_library_dir, kPlotFiles[i].file);
    }
  }

  void listen();
  void accept();
  void drain();
  std::size_t drain_once();  ///< the rows taken
  void schedule_drain();
  void finish(std::function<void()> done);
  nlohmann::json status_json() const;
  LiveCounters snapshot() const;
  bool host_allowed(std::string_view host) const;
  /// Why `req` is refused before any route looks at it (a Host or Origin given twice: 400; a
  /// Host not naming this server: 403), counted; nothing when it may go on.
  std::optional<std::pair<http::status, std::string>> screen(
      const http::request<http::string_body>& req);
  /// Why a stop or a stream (`what`) is refused for its Origin, counted; "" when the Origin is
  /// absent (not a browser) or this server's own page.
  std::string foreign_origin(const http::request<http::string_body>& req, std::string_view what);
  /// The answer to `req` by its route (after screen()).
  http::response<http::string_body> handle(const http::request<http::string_body>& req);
  http::response<http::string_body> report_route(const http::request<http::string_body>& req,
                                                 std::string_view path);
  http::response<http::string_body> stop_route(const http::request<http::string_body>& req);
  http::response<http::string_body> session_route(const http::request<http::string_body>& req);
  /// 405 with the methods `allowed`, counted.
  http::response<http::string_body> wrong_method(const http::request<http::string_body>& req,
                                                 const char* allowed,
                                                 const char* why = "method not allowed");
  void take(const SessionRow& row);

  LiveOptions options;
  OperatorSignals& signals;
  const std::string token;
  /// kPlotFiles' contents, read once at the start (a live session only).
  std::array<std::string, std::size(kPlotFiles)> plot_bodies;
  LiveRing ring;
  struct TrialChange {
    int index = -1;
    double t_s = 0.0;
  };
  boost::lockfree::spsc_queue<TrialChange> trial_changes{256};  ///< tune: loop -> this thread
  std::atomic<std::uint64_t> trial_changes_dropped{0};
  std::uint16_t bound_port = 0;
  std::string hostname = machine_name();
  bool loopback_only = true;

  std::atomic<std::uint64_t> rows_seen{0}, client_rows_sent{0}, client_rows_dropped{0},
      stream_clients{0}, http_requests{0}, stop_requests{0}, stop_refused{0}, host_refused{0},
      origin_refused{0}, stream_evicted{0}, not_found{0}, bad_method{0}, connections_refused{0},
      connections_evicted{0}, bad_requests{0};
  // Changed on this thread only; atomic so that counters() may read it from another.
  std::atomic<int> connections{0};

  // Server-thread state.
  std::vector<SessionRow> batch;  ///< rows taken from the ring in one drain
  std::deque<SessionRow> history;
  /// The WebSocket viewers, oldest first, from their upgrade request on (handshake included).
  std::vector<std::weak_ptr<WsClient>> clients;
  /// At most this many viewers (LiveOptions::max_stream_clients, resolved): the other
  /// connections are left to the page, /api/status and STOP.
  int stream_cap = 0;
  /// Closes the oldest viewer (for a newer one beyond stream_cap); false when there is none.
  bool evict_oldest_viewer();
  /// HTTP connections not upgraded to WebSocket, oldest first: at the cap the oldest one is
  /// closed to make room (one waiting for a request first, else one being answered), so that
  /// held connections can never keep a STOP from the page out (the viewers, below their own
  /// cap, are never closed for it).
  std::list<std::weak_ptr<HttpConnection>> http_connections;
  bool evict_oldest_http();
  std::filesystem::path dir;
  bool session_known = false, session_over = false;
  SessionRow last{};
  bool have_row = false;
  std::vector<std::pair<SessionState, double>> timeline;
  double tilt_limit = 0.0, tracking_limit = 0.0, imu_silence_us = 0.0, late_limit_us = 0.0;
  double step_s = 0.0;
  nlohmann::json trials;  ///< tune: the planned trials; null otherwise
  std::vector<TrialChange> trial_timeline;

  // Declared after the state above: destroying `ioc` destroys the connections still pending,
  // which count themselves out of `connections`.
  asio::io_context ioc{1};
  Tcp::acceptor acceptor;
  asio::steady_timer drain_timer;
  asio::executor_work_guard<asio::io_context::executor_type> work;
  HelperThread thread;  // last: joined before anything it uses goes
};

// One WebSocket client of /api/stream. Its writes go out one at a time; what piles up behind a
// slow reader is bounded by client_queue_bytes.
class WsClient : public std::enable_shared_from_this<WsClient> {
 public:
  WsClient(Tcp::socket socket, LiveServer::Impl& server, double rate_hz, StreamForm form)
      : ws_(std::move(socket)), server_(server), rate_hz_(rate_hz), form_(form) {}
  ~WsClient() { --server_.connections; }

  /// Counts the client among the viewers at once (so that their cap holds during handshakes
  /// too), then answers the upgrade; the history, then the live rows, once it is accepted.
  void accept(http::request<http::string_body> req) {
    server_.clients.push_back(weak_from_this());
    ++server_.stream_clients;
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.async_accept(req, [self = shared_from_this()](beast::error_code ec) {
      if (ec || !self->open_) return self->close();
      self->accepted_ = true;
      if (self->form_ == StreamForm::kBinary) self->queue(binary_schema(), true);
      self->offer(self->server_.history.begin(), self->server_.history.end(), nullptr);
      self->read();
    });
  }

  // Queues the rows of [begin, end) this client's rate keeps, in its form (`json`: the rows'
  // JSON, index-aligned, or null to format them here when they are wanted), as messages of at
  // most kRowsPerMessage rows.
  // A message that would take the client's unsent data beyond client_queue_bytes is dropped,
  // its rows counted; the next message sent says how many were lost so far.
  template <typename It>
  void offer(It begin, It end, const std::vector<std::string>* json) {
    if (!accepted_) return;  // its handshake's end offers it the history, these rows included
    constexpr std::uint64_t kRowsPerMessage = 256;
    std::string message;
    std::uint64_t count = 0;
    std::size_t i = 0;
    for (It it = begin; it != end; ++it, ++i) {
      // One row per 1/rate of session time: slot k holds [k/rate, (k+1)/rate).
      const auto slot = static_cast<std::int64_t>(std::floor(it->t_s * rate_hz_ + 1e-6));
      if (have_slot_ && slot == last_slot_) continue;
      have_slot_ = true;
      last_slot_ = slot;
      if (form_ == StreamForm::kBinary) {
        if (count++ == 0) message.assign(kBinaryHeaderBytes, '\0');
        append_row_binary(message, *it);
      } else {
        message += count++ == 0 ? "{\"rows\":[" : ",";
        message += json != nullptr ? (*json)[i] : row_json(*it);
      }
      if (count == kRowsPerMessage) {
        send(std::move(message), count);
        message.clear();
        count = 0;
      }
    }
    if (count > 0) send(std::move(message), count);
  }

  bool open() const { return open_; }
  bool wants_json() const { return form_ == StreamForm::kJson; }

  /// Sends what is queued, then a WebSocket close; `done` runs once the client is closed (or
  /// at once when it already is).
  void finish(std::function<void()> done) {
    done_ = std::move(done);
    if (!open_ || !accepted_) return close();
    if (!writing_) close_gracefully();
  }

  /// Closes the connection at once: a newer viewer takes its place (the page reconnects).
  void evict() { close(); }

 private:
  void close_gracefully() {
    ws_.async_close(websocket::close_code::normal,
                    [self = shared_from_this()](beast::error_code) { self->close(); });
  }

  void send(std::string message, std::uint64_t count) {
    if (queued_bytes_ + message.size() > server_.options.client_queue_bytes) {
      dropped_ += count;
      server_.client_rows_dropped += count;
      return;
    }
    if (form_ == StreamForm::kBinary) {
      message.replace(0, 4, "AXR1");
      put_le(message, 4, count, 4);
      put_le(message, 8, dropped_, 8);
      put_le(message, 16, server_.ring.dropped(), 8);
    } else {
      message +=
          fmt::format("],\"dropped\":{},\"ring_dropped\":{}}}", dropped_, server_.ring.dropped());
    }
    sent_ += count;
    server_.client_rows_sent += count;
    queue(std::move(message), form_ == StreamForm::kJson);
  }

  void queue(std::string message, bool text) {
    queued_bytes_ += message.size();
    queue_.push_back({std::move(message), text});
    if (!writing_) write();
  }

  void write() {
    writing_ = true;
    ws_.text(queue_.front().text);
    ws_.async_write(asio::buffer(queue_.front().data),
                    [self = shared_from_this()](beast::error_code ec, std::size_t) {
                      self->queued_bytes_ -= self->queue_.front().data.size();
                      self->queue_.pop_front();
                      self->writing_ = false;
                      if (ec) {
                        self->close();
                        return;
                      }
                      if (!self->queue_.empty()) {
                        self->write();
                      } else if (self->done_) {
                        self->close_gracefully();
                      }
                    });
  }

  // Reading keeps the connection's control frames (ping, close) answered; a client may change
  // its rate with a text message {"rate": HZ}.
  void read() {
    ws_.async_read(in_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        self->close();
        return;
      }
      try {
        const auto j = nlohmann::json::parse(beast::buffers_to_string(self->in_.data()));
        if (j.contains("rate") && j["rate"].is_number()) {
          const double r = j["rate"].get<double>();
          if (std::isfinite(r)) self->rate_hz_ = std::clamp(r, kMinRateHz, kMaxRateHz);
        }
      } catch (const nlohmann::json::exception&) {
        // Anything else a client says is ignored: the stream is one way.
      }
      self->in_.consume(self->in_.size());
      self->read();
    });
  }

  void close() {
    if (open_) {
      open_ = false;
      --server_.stream_clients;
      beast::error_code ignored;
      beast::get_lowest_layer(ws_).socket().close(ignored);
    }
    if (done_) std::exchange(done_, nullptr)();
  }

  websocket::stream<beast::tcp_stream> ws_;
  LiveServer::Impl& server_;
  double rate_hz_;
  StreamForm form_;
  bool have_slot_ = false;
  std::int64_t last_slot_ = 0;
  struct Outgoing {
    std::string data;
    bool text;  ///< a WebSocket text message (JSON), else binary
  };
  std::deque<Outgoing> queue_;
  std::size_t queued_bytes_ = 0;
  bool writing_ = false;
  bool open_ = true;
  bool accepted_ = false;  ///< the handshake is done: rows may be written
  std::uint64_t sent_ = 0, dropped_ = 0;
  beast::flat_buffer in_;
  std::function<void()> done_;  ///< set by finish()
};

// One HTTP connection: requests answered in turn (keep-alive), or handed over to a WsClient.
class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  HttpConnection(Tcp::socket socket, LiveServer::Impl& server)
      : stream_(std::move(socket)), server_(server) {}
  ~HttpConnection() {
    if (registered_) server_.http_connections.erase(slot_);
    if (!upgraded_) --server_.connections;
  }

  /// Registers the connection among the HTTP ones (for eviction at the cap), then reads.
  void start() {
    slot_ = server_.http_connections.insert(server_.http_connections.end(), weak_from_this());
    registered_ = true;
    read();
  }

  /// True while the connection waits for (or reads) a request: no answer of ours is in flight.
  bool idle() const { return reading_ && !evicted_; }
  bool evicted() const { return evicted_; }

  /// Closes the connection to make room for a newer one; its pending read ends aborted.
  void evict() {
    evicted_ = true;
    beast::error_code ignored;
    stream_.socket().shutdown(Tcp::socket::shutdown_both, ignored);
    stream_.socket().close(ignored);
  }

  void read() {
    reading_ = true;
    parser_.emplace();
    parser_->header_limit(kHeaderLimit);
    parser_->body_limit(kBodyLimit);
    stream_.expires_after(kReadTimeout);
    http::async_read(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_read(ec); });
  }

 private:
  void on_read(beast::error_code ec) {
    reading_ = false;
    if (evicted_) return;
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::operation_aborted || ec == asio::error::connection_reset) {
      return shutdown();
    }
    if (ec) {
      // Malformed or oversized: one plain answer, then the connection is closed.
      ++server_.bad_requests;
      return refuse(ec == http::error::header_limit ? http::status::request_header_fields_too_large
                                                    : http::status::bad_request,
                    ec.message());
    }
    auto req = parser_->release();
    ++server_.http_requests;
    if (auto refusal = server_.screen(req)) return refuse(refusal->first, refusal->second);
    const std::string_view target(req.target().data(), req.target().size());
    if (target.substr(0, target.find('?')) == "/api/stream" && websocket::is_upgrade(req) &&
        server_.options.report_dirs.empty()) {
      return upgrade(std::move(req));
    }
    write(server_.handle(req));
  }

  // /api/stream's upgrade: refused (and closed) for a foreign Origin or a bad query; else the
  // socket goes to a WsClient, the oldest viewer closed first when the viewers are at their cap.
  void upgrade(http::request<http::string_body> req) {
    if (auto why = server_.foreign_origin(req, "stream"); !why.empty())
      return refuse(http::status::forbidden, why);
    const std::string_view target(req.target().data(), req.target().size());
    double rate = server_.options.default_rate_hz;
    const std::string asked = query_value(target, "rate");
    char* end = nullptr;
    if (!asked.empty()) rate = std::strtod(asked.c_str(), &end);
    if (!asked.empty() && (end != asked.c_str() + asked.size() || !std::isfinite(rate) ||
                           rate < kMinRateHz || rate > kMaxRateHz)) {
      return refuse(http::status::bad_request,
                    fmt::format("rate '{}' must be a number in [{:g}, {:g}] rows/s", asked,
                                kMinRateHz, kMaxRateHz));
    }
    const std::string form_name = query_value(target, "format");
    if (!form_name.empty() && form_name != "json" && form_name != "binary")
      return refuse(http::status::bad_request,
                    fmt::format("format '{}' must be json or binary", form_name));
    const auto form = form_name == "binary" ? StreamForm::kBinary : StreamForm::kJson;
    if (server_.stream_clients >= static_cast<std::uint64_t>(server_.stream_cap))
      server_.evict_oldest_viewer();
    stream_.expires_never();
    upgraded_ = true;
    server_.http_connections.erase(slot_);
    registered_ = false;
    auto client = std::make_shared<WsClient>(stream_.release_socket(), server_, rate, form);
    client->accept(std::move(req));
  }

  // A stream request refused: one plain answer saying why, then the connection is closed.
  void refuse(http::status status, const std::string& why) {
    http::response<http::string_body> res{status, 11};
    res.set(http::field::content_type, "text/plain; charset=utf-8");
    res.body() = why + "\n";
    res.keep_alive(false);
    res.prepare_payload();
    write(std::move(res));
  }

  void write(http::response<http::string_body> res) {
    response_ = std::make_shared<http::response<http::string_body>>(std::move(res));
    stream_.expires_after(kReadTimeout);
    http::async_write(stream_, *response_,
                      [self = shared_from_this()](beast::error_code ec, std::size_t) {
                        if (ec || !self->response_->keep_alive()) return self->shutdown();
                        self->read();
                      });
  }

  void shutdown() {
    beast::error_code ignored;
    stream_.socket().shutdown(Tcp::socket::shutdown_send, ignored);
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> response_;
  LiveServer::Impl& server_;
  bool upgraded_ = false;
  bool registered_ = false;
  bool reading_ = false;
  bool evicted_ = false;
  std::list<std::weak_ptr<HttpConnection>>::iterator slot_;
};

bool LiveServer::Impl::evict_oldest_http() {
  // One waiting for a request first; else one still being answered (its request was handled
  // already: a stop it carried has reached the session), so that clients that never read their
  // answers cannot hold the slots either.
  for (const bool idle_only : {true, false}) {
    for (const auto& weak : http_connections) {
      auto connection = weak.lock();
      if (connection && !connection->evicted() && (connection->idle() || !idle_only)) {
        connection->evict();
        ++connections_evicted;
        return true;
      }
    }
  }
  return false;
}

bool LiveServer::Impl::evict_oldest_viewer() {
  for (const auto& weak : clients) {
    if (auto client = weak.lock(); client && client->open()) {
      client->evict();
      ++stream_evicted;
      return true;
    }
  }
  return false;
}

LiveCounters LiveServer::Impl::snapshot() const {
  LiveCounters c;
  c.rows_pushed = ring.pushed();
  c.ring_dropped = ring.dropped();
  c.rows_seen = rows_seen.load();
  c.client_rows_sent = client_rows_sent.load();
  c.client_rows_dropped = client_rows_dropped.load();
  c.stream_clients = stream_clients.load();
  c.http_requests = http_requests.load();
  c.stop_requests = stop_requests.load();
  c.stop_refused = stop_refused.load();
  c.host_refused = host_refused.load();
  c.origin_refused = origin_refused.load();
  c.stream_evicted = stream_evicted.load();
  c.not_found = not_found.load();
  c.bad_method = bad_method.load();
  c.connections_refused = connections_refused.load();
  c.connections_evicted = connections_evicted.load();
  c.connections_open = static_cast<std::uint64_t>(std::max(0, connections.load()));
  c.bad_requests = bad_requests.load();
  return c;
}

void LiveServer::Impl::listen() {
  const auto& e = options.endpoint;
  boost::system::error_code ec;
  const auto address = asio::ip::make_address(e.address, ec);
  const std::string name = address.is_v6() ? fmt::format("[{}]:{}", e.address, e.port)
                                           : fmt::format("{}:{}", e.address, e.port);
  auto fail = [&](const char* what) {
    throw std::invalid_argument(fmt::format(
        "{} {}: cannot {} ({}); give another [ADDR:]PORT",
        options.report_dirs.empty() ? "--live" : "report --serve", name, what, ec.message()));
  };
  if (ec) fail("parse the address");
  const Tcp::endpoint endpoint(address, e.port);
  acceptor.open(endpoint.protocol(), ec);
  if (ec) fail("open a socket");
  // Without this a port held by a closed session's TIME_WAIT connections is refused for a
  // minute; a port a live process listens on is still refused.
  acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  acceptor.bind(endpoint, ec);
  if (ec) fail("listen there");
  acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) fail("listen there");
  bound_port = acceptor.local_endpoint().port();
  loopback_only = address.is_loopback();
}

void LiveServer::Impl::accept() {
  acceptor.async_accept([this](beast::error_code ec, Tcp::socket socket) {
    if (ec == asio::error::operation_aborted) return;
    if (!ec) {
      // At the cap the oldest HTTP connection makes room (it is counted out when its aborted
      // read or write has run, so `connections` may stand above the cap meanwhile). The viewers
      // are capped below max_connections, so only while every HTTP one is being closed already
      // is the newcomer closed.
      if (connections >= options.max_connections && !evict_oldest_http()) {
        ++connections_refused;
        beast::error_code ignored;
        socket.close(ignored);
      } else {
        ++connections;
        std::make_shared<HttpConnection>(std::move(socket), *this)->start();
      }
    }
    accept();
  });
}

void LiveServer::Impl::take(const SessionRow& row) {
  if (!have_row || row.state != last.state) timeline.emplace_back(row.state, row.t_s);
  last = row;
  have_row = true;
  history.push_back(row);
  while (!history.empty() && history.front().t_s < row.t_s - options.history_s) history.pop_front();
}

void LiveServer::Impl::drain() {
  drain_once();
  schedule_drain();
}

std::size_t LiveServer::Impl::drain_once() {
  trial_changes.consume_all([this](const TrialChange& c) { trial_timeline.push_back(c); });
  const std::size_t n = ring.pop(batch.data(), batch.size());
  if (n > 0) {
    // Each row's JSON is made once for all the JSON clients (and not at all without one).
    bool any_json = false;
    for (const auto& weak : clients)
      if (auto client = weak.lock(); client && client->open() && client->wants_json())
        any_json = true;
    std::vector<std::string> json;
    json.reserve(any_json ? n : 0);
    for (std::size_t i = 0; i < n; ++i) {
      take(batch[i]);
      if (any_json) json.push_back(row_json(batch[i]));
    }
    for (auto it = clients.begin(); it != clients.end();) {
      auto client = it->lock();
      if (!client || !client->open()) {
        it = clients.erase(it);
        continue;
      }
      client->offer(batch.begin(), batch.begin() + static_cast<std::ptrdiff_t>(n),
                    any_json ? &json : nullptr);
      ++it;
    }
    // Counted once every client has been offered the batch, so that a reader who sees
    // rows_seen reach rows_pushed also sees every one of those rows queued or dropped (under
    // ASan a batch of 8192 rows took longer than the tests' grace period to offer).
    rows_seen += n;
  }
  return n;
}

// The session's last rows (its end state) to every client, then a close to each; `done` once
// all are closed.
void LiveServer::Impl::finish(std::function<void()> done) {
  drain_timer.cancel();
  while (drain_once() > 0) {
  }
  auto pending = std::make_shared<std::size_t>(0);
  std::vector<std::shared_ptr<WsClient>> open;
  for (const auto& weak : clients)
    if (auto client = weak.lock(); client && client->open()) open.push_back(std::move(client));
  if (open.empty()) return done();
  *pending = open.size();
  for (const auto& client : open) {
    client->finish([pending, done] {
      if (--*pending == 0) done();
    });
  }
}

void LiveServer::Impl::schedule_drain() {
  drain_timer.expires_after(std::chrono::microseconds(
      static_cast<std::int64_t>(std::max(0.001, options.drain_interval_s) * 1e6)));
  drain_timer.async_wait([this](beast::error_code ec) {
    if (!ec) drain();
  });
}

// Host names this server: an IP literal or localhost when it listens on loopback only, or this
// machine's name as well when it listens beyond; with our port when a port is given. A DNS
// name of someone else's (DNS rebinding: evil.example resolving to 127.0.0.1) is refused.
bool LiveServer::Impl::host_allowed(std::string_view host) const {
  if (host.empty()) return false;
  std::string_view name = host, port;
  if (host.front() == '[') {
    const auto close = host.find(']');
    if (close == std::string_view::npos) return false;
    name = host.substr(1, close - 1);
    if (close + 1 < host.size()) {
      if (host[close + 1] != ':') return false;
      port = host.substr(close + 2);
    }
  } else if (const auto colon = host.rfind(':'); colon != std::string_view::npos) {
    name = host.substr(0, colon);
    port = host.substr(colon + 1);
  }
  if (!port.empty() && port != std::to_string(bound_port)) return false;
  if (name == "localhost") return true;
  boost::system::error_code ec;
  const auto address = asio::ip::make_address(std::string(name), ec);
  if (!ec) return !loopback_only || address.is_loopback();
  return !loopback_only && !hostname.empty() && name == hostname;
}

std::optional<std::pair<http::status, std::string>> LiveServer::Impl::screen(
    const http::request<http::string_body>& req) {
  for (const auto field : {http::field::host, http::field::origin}) {
    if (req.count(field) > 1) {
      ++bad_requests;
      const auto name = http::to_string(field);
      return std::pair{http::status::bad_request,
                       fmt::format("two {} headers: which one is meant is ambiguous; send one",
                                   std::string_view(name.data(), name.size()))};
    }
  }
  if (!host_allowed(
          std::string_view(req[http::field::host].data(), req[http::field::host].size()))) {
    ++host_refused;
    return std::pair{http::status::forbidden, std::string("Host does not name this server")};
  }
  return std::nullopt;
}

// A browser names the page a request comes from in Origin; ours is http:// + the Host it was
// served under (host_allowed has checked that Host already).
std::string LiveServer::Impl::foreign_origin(const http::request<http::string_body>& req,
                                             std::string_view what) {
  const std::string_view origin(req[http::field::origin].data(), req[http::field::origin].size());
  const std::string_view host(req[http::field::host].data(), req[http::field::host].size());
  if (origin.empty() || (origin.starts_with("http://") && origin.substr(7) == host)) return {};
  ++origin_refused;
  return fmt::format(
      "{} refused: Origin '{}' is not this server's page (http://{}); a page of another site "
      "may not {} the session",
      what, origin, host, what == "stop" ? "stop" : "watch");
}

nlohmann::json LiveServer::Impl::status_json() const {
  nlohmann::json j;
  j["session"] = session_known ? nlohmann::json(dir.string()) : nlohmann::json(nullptr);
  j["session_over"] = session_over;
  j["step_s"] = step_s;
  const SessionRow& r = last;
  j["have_row"] = have_row;
  j["line"] = have_row ? status_line_text(r) : std::string();
  j["row"] = have_row ? nlohmann::json::parse(row_json(r)) : nlohmann::json(nullptr);
  // The live line's fields by its names.
  j["t_s"] = r.t_s;
  j["state"] = std::string(state_name(r.state));
  j["target_rad"] = r.target_rad;
  j["meas_angle_rad"] = r.meas_angle_rad;
  j["err_est_rad"] = r.err_est_rad;
  j["u_cmd_nm"] = r.u_cmd_nm;
  j["imu_rate_hz"] = r.imu_rate_hz;
  j["esc_rate_hz"] = r.esc_rate_hz;
  auto monitor = [](const char* name, double value, double limit, const char* unit) {
    return nlohmann::json{{"name", name},
                          {"value", std::isfinite(value) ? nlohmann::json(value) : nullptr},
                          {"limit", limit},
                          {"unit", unit},
                          {"fraction", limit > 0.0 && std::isfinite(value) ? value / limit : 0.0}};
  };
  j["monitors"] = nlohmann::json::array(
      {monitor("tilt", std::max(std::abs(r.est_angle_rad), std::abs(r.meas_angle_rad)), tilt_limit,
               "rad"),
       monitor("tracking error", std::abs(r.ref_angle_rad - r.est_angle_rad), tracking_limit,
               "rad"),
       monitor("IMU age", r.imu_age_us, imu_silence_us, "us"),
       monitor("loop lateness", r.loop_late_us, late_limit_us, "us")});
  nlohmann::json tl = nlohmann::json::array();
  for (const auto& [state, t] : timeline)
    tl.push_back({{"state", std::string(state_name(state))}, {"t_s", t}});
  j["timeline"] = tl;
  j["bus"] = {{"tx_frames", r.bus_tx_frames},       {"rx_frames", r.bus_rx_frames},
              {"tx_failures", r.bus_tx_failures},   {"rx_lost", r.bus_rx_lost},
              {"error_frames", r.bus_error_frames}, {"decode_errors", r.decode_errors}};
  j["stops"] = signals.stops.load();
  if (!trials.is_null()) {
    const int current = trial_timeline.empty() ? -1 : trial_timeline.back().index;
    nlohmann::json trial_tl = nlohmann::json::array();
    for (const auto& c : trial_timeline) trial_tl.push_back({{"trial", c.index}, {"t_s", c.t_s}});
    j["tune"] = {{"trials", trials},
                 {"current", current},  // 0-based index into trials; -1: a hold
                 {"timeline", trial_tl},
                 {"changes_dropped", trial_changes_dropped.load()}};
  }
  j["counters"] = to_json(snapshot());
  j["counters"]["stream_clients"] = stream_clients.load();
  return j;
}

namespace {

using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

// An answer to `req`, never cached (but where the caller says otherwise).
Response answer(const Request& req, http::status status, std::string content_type,
                std::string body) {
  Response res{status, req.version()};
  res.set(http::field::content_type, content_type);
  res.set(http::field::cache_control, "no-store");
  res.keep_alive(req.keep_alive());
  res.body() = std::move(body);
  res.prepare_payload();
  return res;
}

Response text(const Request& req, http::status status, const std::string& body) {
  return answer(req, status, "text/plain; charset=utf-8", body + "\n");
}

}  // namespace

Response LiveServer::Impl::wrong_method(const Request& req, const char* allowed, const char* why) {
  ++bad_method;
  auto res = text(req, http::status::method_not_allowed, why);
  res.set(http::field::allow, allowed);
  return res;
}

// report --serve: finished sessions, read-only; nothing of the live routes.
Response LiveServer::Impl::report_route(const Request& req, std::string_view path) {
  if (req.method() != http::verb::get)
    return wrong_method(req, "GET", "method not allowed: read-only");
  ReportAnswer a = report_answer(options.report_dirs, path);
  if (a.status == 404) ++not_found;
  auto res = answer(req, static_cast<http::status>(a.status), a.content_type, std::move(a.body));
  if (!a.download_name.empty())
    res.set(http::field::content_disposition,
            fmt::format("attachment; filename=\"{}\"", a.download_name));
  return res;
}

// POST /api/stop: the operator's stop, from this server's page with this session's token only.
Response LiveServer::Impl::stop_route(const Request& req) {
  if (req.method() != http::verb::post) return wrong_method(req, "POST");
  if (auto why = foreign_origin(req, "stop"); !why.empty()) {
    ++stop_refused;
    return text(req, http::status::forbidden, why);
  }
  const std::string_view given(req["X-Axisbench-Token"].data(), req["X-Axisbench-Token"].size());
  if (!same_token(given, token)) {
    ++stop_refused;
    return text(req, http::status::forbidden,
                "stop refused: the token of this session (X-Axisbench-Token) is needed");
  }
  ++stop_requests;
  signals.request_stop(0);
  return answer(req, http::status::ok, "application/json",
                nlohmann::json{{"stops", signals.stops.load()}}.dump());
}

// GET /api/session: session.json as it stands.
Response LiveServer::Impl::session_route(const Request& req) {
  if (!session_known) return text(req, http::status::service_unavailable, "no session yet");
  auto body = read_whole_file(dir / "session.json");
  if (!body) return text(req, http::status::service_unavailable, "session.json cannot be read");
  return answer(req, http::status::ok, "application/json", std::move(*body));
}

Response LiveServer::Impl::handle(const Request& req) {
  const std::string_view target(req.target().data(), req.target().size());
  const std::string_view path = target.substr(0, target.find('?'));
  if (!options.report_dirs.empty()) return report_route(req, path);
  if (path == "/api/stop") return stop_route(req);
  const bool get = req.method() == http::verb::get;
  if (path == "/") {
    if (!get) return wrong_method(req, "GET");
    return answer(req, http::status::ok, "text/html; charset=utf-8", live_page(token));
  }
  for (std::size_t i = 0; i < plot_bodies.size(); ++i) {
    if (path != kPlotFiles[i].path) continue;
    if (!get) return wrong_method(req, "GET");
    auto res = answer(req, http::status::ok, kPlotFiles[i].content_type, plot_bodies[i]);
    res.set(http::field::cache_control, "max-age=3600");  // the same file all session long
    return res;
  }
  if (path == "/api/status") {
    if (!get) return wrong_method(req, "GET");
    return answer(req, http::status::ok, "application/json", status_json().dump());
  }
  if (path == "/api/session") {
    if (!get) return wrong_method(req, "GET");
    return session_route(req);
  }
  if (path == "/api/stream") {
    if (!get) return wrong_method(req, "GET");
    return text(req, http::status::bad_request, "a WebSocket upgrade is expected here");
  }
  ++not_found;
  return text(req, http::status::not_found, "not found");
}

LiveServer::LiveServer(const LiveOptions& options, OperatorSignals& signals)
    : impl_(std::make_unique<Impl>(options, signals)) {
  for (const char c : impl_->token) {
    if (!std::isalnum(static_cast<unsigned char>(c)))
      throw std::invalid_argument("the live view's stop token must be letters and digits");
  }
  impl_->listen();
  impl_->accept();
  impl_->schedule_drain();
  impl_->thread = HelperThread("axisbench-live", [impl = impl_.get()] { impl->ioc.run(); });
}

LiveServer::~LiveServer() {
  // A last look for the pages still open: the rows left in the ring (the session's end state)
  // go to every client, then a WebSocket close, waited for at most kFinalFlush (a client that
  // does not read holds it no longer than that).
  constexpr auto kFinalFlush = std::chrono::seconds(2);
  auto flushed = std::make_shared<std::promise<void>>();
  auto future = flushed->get_future();
  asio::post(impl_->ioc,
             [impl = impl_.get(), flushed] { impl->finish([flushed] { flushed->set_value(); }); });
  future.wait_for(kFinalFlush);
  impl_->work.reset();
  impl_->ioc.stop();
  impl_->thread.join();
}

std::uint16_t LiveServer::port() const { return impl_->bound_port; }
const std::string& LiveServer::token() const { return impl_->token; }

std::string LiveServer::url() const {
  const auto& a = impl_->options.endpoint.address;
  return a.find(':') != std::string::npos ? fmt::format("http://[{}]:{}/", a, port())
                                          : fmt::format("http://{}:{}/", a, port());
}

LiveCounters LiveServer::counters() const { return impl_->snapshot(); }

RowSink& LiveServer::row_sink() { return impl_->ring; }

nlohmann::json LiveServer::counters_json() const { return to_json(counters()); }

void LiveServer::session_started(const std::filesystem::path& dir, const Config& config) {
  const double late_us = config.safety.overrun_late_us > 0.0 ? config.safety.overrun_late_us
                                                             : 0.5 * config.control.step_s * 1e6;
  asio::post(impl_->ioc,
             [impl = impl_.get(), dir, late_us, tilt = config.safety.tilt_limit_rad,
              tracking = config.safety.tracking_error_limit_rad,
              imu_us = config.safety.imu_silence_timeout_s * 1e6, step = config.control.step_s] {
               impl->dir = dir;
               impl->session_known = true;
               impl->session_over = false;
               impl->tilt_limit = tilt;
               impl->tracking_limit = tracking;
               impl->imu_silence_us = imu_us;
               impl->late_limit_us = late_us;
               impl->step_s = step;
             });
}

void LiveServer::trials_planned(const nlohmann::json& trials) {
  asio::post(impl_->ioc, [impl = impl_.get(), trials] { impl->trials = trials; });
}

void LiveServer::trial_running(int index, double t_s) noexcept {
  if (!impl_->trial_changes.push({index, t_s})) ++impl_->trial_changes_dropped;
}

void LiveServer::session_finished() {
  asio::post(impl_->ioc, [impl = impl_.get()] { impl->session_over = true; });
}

}  // namespace axisbench::bench
