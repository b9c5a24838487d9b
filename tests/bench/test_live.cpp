// The live view: its ring against the loop, its HTTP and WebSocket answers, the stop
// token rule, and a stalled client against whole sessions on the virtual clock. Every figure
// asserted is a counter or a row count per second of session time, never a wall-clock time.

#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <thread>
#include <utility>  // before Asio: Boost 1.74's awaitable.hpp uses std::exchange

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <nlohmann/json.hpp>

#include "axisbench/analysis/report.hpp"
#include "axisbench/live/live_ring.hpp"
#include "axisbench/live/live_server.hpp"
#include "axisbench/live/report_server.hpp"
#include "axisbench/procedures/tune.hpp"
#include "session_test_support.hpp"

namespace axisbench::bench {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using Tcp = asio::ip::tcp;

struct Reply {
  int status = 0;
  std::string body;
  std::string allow;
  std::string content_type;
  std::string content_disposition;
};

// One HTTP/1.1 request to the server on loopback; `host` replaces the Host header.
Reply request(std::uint16_t port, http::verb verb, const std::string& target,
              const std::map<std::string, std::string>& headers = {},
              const std::string& host = "") {
  asio::io_context ioc;
  Tcp::socket socket(ioc);
  socket.connect({asio::ip::make_address("127.0.0.1"), port});
  http::request<http::string_body> req{verb, target, 11};
  req.set(http::field::host, host.empty() ? fmt::format("127.0.0.1:{}", port) : host);
  for (const auto& [name, value] : headers) req.set(name, value);
  req.keep_alive(false);
  req.prepare_payload();
  http::write(socket, req);
  beast::flat_buffer buffer;
  http::response<http::string_body> res;
  http::read(socket, buffer, res);
  return {static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::allow]),
          std::string(res[http::field::content_type]),
          std::string(res[http::field::content_disposition])};
}

std::string file_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Reply get(std::uint16_t port, const std::string& target) {
  return request(port, http::verb::get, target);
}

Reply stop(std::uint16_t port, const std::map<std::string, std::string>& headers) {
  return request(port, http::verb::post, "/api/stop", headers);
}

// A session on the virtual clock, the built-in emulator, into a fresh folder.
RunOptions virtual_session(const std::string& name, double duration_s,
                           std::vector<std::string> overrides = {}) {
  RunOptions o;
  for (const auto& s : overrides) apply_override(o.config, s);
  o.config.session.calibration_file = (testing::fresh_dir(name + "_cal") / "none.json").string();
  o.profile_spec = "square:low=0,high=0.1,period=4";
  o.duration_s = duration_s;
  o.virtual_clock = true;
  o.quiet = true;
  o.out_dir = testing::fresh_dir(name).string();
  return o;
}

LiveOptions loopback_any_port() {
  LiveOptions o;
  o.endpoint.port = 0;
  o.token = "t0ken0123456789abcdef";
  return o;
}

// Polls `done` every 5 ms, at most `tries` times: true once it holds. Bounded, so that what never
// happens fails the test instead of hanging it; the bound is a timeout, never the behaviour tested.
template <class Done>
bool poll_until(int tries, Done done) {
  for (int i = 0; i < tries; ++i) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return done();
}

// Waits (bounded) until the server has taken every row the loop gave the ring.
void wait_drained(const LiveServer& server) {
  poll_until(2000, [&] {
    const auto c = server.counters();
    return c.rows_seen == c.rows_pushed;
  });
  // rows_seen counts a batch only after it was offered to every client: nothing to wait for.
}

// A virtual-clock session watched by `server`, run to its end, and every row it pushed taken by
// the server (offered to every client).
ProcedureResult watched_session(LiveServer& server, OperatorSignals& signals,
                                const std::string& name, double duration_s) {
  auto o = virtual_session(name, duration_s);
  o.watcher = &server;
  auto result = run_session(o, signals);
  wait_drained(server);
  return result;
}

nlohmann::json status_of(std::uint16_t port) {
  const auto r = get(port, "/api/status");
  EXPECT_EQ(r.status, 200);
  return nlohmann::json::parse(r.body);
}

// Polls /api/status until the session is in `state` (bounded: a session that never gets there
// fails the test, it does not hang it).
bool wait_for_state(std::uint16_t port, const std::string& state) {
  return poll_until(3000, [&] { return status_of(port).value("state", "") == state; });
}

TEST(LiveRing, NeverBlocksTheWriterAndCountsWhatItDrops) {
  LiveRing ring(4);
  SessionRow row;
  // No reader at all: every push returns at once (a push that waited would hang this test).
  for (std::uint64_t i = 0; i < 10; ++i) {
    row.step = i;
    ring.on_row(row);
  }
  EXPECT_EQ(ring.pushed(), 4u);
  EXPECT_EQ(ring.dropped(), 6u);
  std::array<SessionRow, 8> out{};
  ASSERT_EQ(ring.pop(out.data(), out.size()), 4u);
  for (std::uint64_t i = 0; i < 4; ++i) EXPECT_EQ(out[i].step, i) << "oldest first";
  // Room again once read.
  row.step = 99;
  ring.on_row(row);
  EXPECT_EQ(ring.pushed(), 5u);
  EXPECT_EQ(ring.dropped(), 6u);
}

TEST(LiveRing, AConcurrentReaderSeesEveryRowInOrderOrItIsCounted) {
  LiveRing ring(64);
  constexpr std::uint64_t kRows = 200000;
  std::atomic<bool> done{false};
  std::uint64_t seen = 0, last = 0;
  bool ordered = true;
  std::thread reader([&] {
    std::array<SessionRow, 32> out{};
    while (true) {
      const bool finished = done.load();
      const std::size_t n = ring.pop(out.data(), out.size());
      for (std::size_t i = 0; i < n; ++i) {
        if (seen > 0 && out[i].step <= last) ordered = false;
        last = out[i].step;
        ++seen;
      }
      if (finished && n == 0) break;
    }
  });
  SessionRow row;
  for (std::uint64_t i = 1; i <= kRows; ++i) {
    row.step = i;
    ring.on_row(row);
  }
  done = true;
  reader.join();
  EXPECT_TRUE(ordered);
  EXPECT_EQ(ring.pushed() + ring.dropped(), kRows);
  EXPECT_EQ(seen, ring.pushed());
}

TEST(LiveEndpoint, ParsesPortAddressAndRefusesTheRest) {
  EXPECT_EQ(parse_live_endpoint("").address, "127.0.0.1");
  EXPECT_EQ(parse_live_endpoint("").port, 8765);
  EXPECT_EQ(parse_live_endpoint("9000").port, 9000);
  EXPECT_EQ(parse_live_endpoint("9000").address, "127.0.0.1") << "loopback unless asked";
  EXPECT_EQ(parse_live_endpoint("0.0.0.0:80").address, "0.0.0.0");
  EXPECT_EQ(parse_live_endpoint("localhost:80").address, "127.0.0.1");
  EXPECT_EQ(parse_live_endpoint("[::1]:81").address, "::1");
  for (const char* bad : {"0", "65536", "-1", "80x", "abc", "1.2.3:80", "host.example:80", "::1:80",
                          "[::1]80", "127.0.0.1:"}) {
    EXPECT_THROW(parse_live_endpoint(bad), std::invalid_argument) << bad;
  }
}

TEST(LiveServer, ServesThePageStatusAndSessionAndRefusesEverythingElse) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto port = server.port();
  ASSERT_NE(port, 0);

  const auto page = get(port, "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(page.body.find("<script src=\"/lib/dygraphs/dygraph.min.js\"></script>"),
            std::string::npos)
      << "the plots are dygraphs', from this server";
  EXPECT_NE(page.body.find("format=binary"), std::string::npos) << "the page reads the binary form";
  const LiveOptions defaults;
  for (const auto& [path, file, type] :
       {std::tuple{"/lib/dygraphs/dygraph.min.js", "dygraph.min.js", "text/javascript"},
        std::tuple{"/lib/dygraphs/dygraph.min.css", "dygraph.min.css", "text/css"}}) {
    const auto served = get(port, path);
    EXPECT_EQ(served.status, 200) << path;
    EXPECT_EQ(served.content_type.rfind(type, 0), 0u) << path << ": " << served.content_type;
    EXPECT_EQ(served.body, file_text(defaults.plot_library_dir / file))
        << path << " is Debian's file as installed";
  }
  EXPECT_EQ(get(port, "/lib/dygraphs/dygraph.js").status, 404)
      << "only the two files the page uses";
  EXPECT_EQ(get(port, "/lib/dygraphs/../../etc/passwd").status, 404);
  EXPECT_NE(page.body.find(">STOP</button>"), std::string::npos);
  EXPECT_NE(page.body.find(server.token()), std::string::npos) << "the stop token is in the page";
  EXPECT_EQ(page.body.find("http://"), std::string::npos) << "nothing fetched from elsewhere";
  EXPECT_EQ(page.body.find("https://"), std::string::npos);
  EXPECT_EQ(get(port, "/api/session").status, 503) << "no session yet";

  auto o = virtual_session("live_http", 8.0);  // the loop closes at ~6 s (cold bus)
  o.watcher = &server;
  const auto result = run_session(o, signals);
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted);
  wait_drained(server);

  const auto status = status_of(port);
  for (const char* key :
       {"t_s", "state", "target_rad", "meas_angle_rad", "err_est_rad", "u_cmd_nm", "imu_rate_hz",
        "esc_rate_hz", "line", "monitors", "timeline", "counters", "row"}) {
    EXPECT_TRUE(status.contains(key)) << key;
  }
  EXPECT_EQ(status["state"], "disarmed");
  EXPECT_TRUE(status["session_over"].get<bool>());
  std::vector<std::string> states;
  for (const auto& e : status["timeline"]) states.push_back(e["state"]);
  EXPECT_NE(std::find(states.begin(), states.end(), "closed_loop"), states.end());
  EXPECT_EQ(states.back(), "disarmed");
  EXPECT_EQ(status["monitors"].size(), 4u);
  EXPECT_DOUBLE_EQ(status["monitors"][0]["limit"].get<double>(), o.config.safety.tilt_limit_rad);
  const auto json = testing::read_json(result.folder / "session.json");
  EXPECT_EQ(status["counters"]["rows_pushed"].get<std::uint64_t>(),
            json["counters"]["steps"].get<std::uint64_t>())
      << "every step reached the ring";

  EXPECT_EQ(json["counters"]["live"]["rows_pushed"], json["counters"]["steps"])
      << "the live view's counters reach session.json";
  EXPECT_GT(status["bus"]["rx_frames"].get<std::uint64_t>(), 0u);
  const auto session = get(port, "/api/session");
  EXPECT_EQ(session.status, 200);
  EXPECT_EQ(nlohmann::json::parse(session.body), json) << "session.json as it stands";

  // Nothing else: no other path, no other method, no foreign Host.
  EXPECT_EQ(get(port, "/api/arm").status, 404);
  EXPECT_EQ(get(port, "/api/gains").status, 404);
  EXPECT_EQ(request(port, http::verb::post, "/api/arm").status, 404);
  EXPECT_EQ(request(port, http::verb::post, "/").status, 405);
  EXPECT_EQ(request(port, http::verb::delete_, "/api/session").status, 405);
  EXPECT_EQ(request(port, http::verb::put, "/api/status").status, 405);
  const auto stop_get = get(port, "/api/stop");
  EXPECT_EQ(stop_get.status, 405);
  EXPECT_EQ(stop_get.allow, "POST");
  EXPECT_EQ(request(port, http::verb::get, "/", {}, "evil.example").status, 403);
  EXPECT_EQ(request(port, http::verb::get, "/", {}, fmt::format("evil.example:{}", port)).status,
            403)
      << "DNS rebinding: a name of someone else's resolving to 127.0.0.1";
  EXPECT_EQ(request(port, http::verb::get, "/", {}, "127.0.0.1:1").status, 403) << "other port";
  EXPECT_EQ(request(port, http::verb::get, "/", {}, fmt::format("localhost:{}", port)).status, 200);
  const auto c = server.counters();
  EXPECT_EQ(c.not_found, 5u);
  EXPECT_EQ(c.bad_method, 4u);
  EXPECT_EQ(c.host_refused, 3u);
  EXPECT_EQ(signals.stops.load(), 0) << "nothing of this stopped anything";
}

// A WebSocket client of /api/stream on loopback.
class StreamClient {
 public:
  /// `origin`: the Origin header a browser would send; empty: none (not a browser).
  StreamClient(std::uint16_t port, const std::string& target, const std::string& origin = "")
      : ws_(ioc_) {
    beast::get_lowest_layer(ws_).connect({asio::ip::make_address("127.0.0.1"), port});
    if (!origin.empty())
      ws_.set_option(websocket::stream_base::decorator(
          [origin](websocket::request_type& req) { req.set(http::field::origin, origin); }));
    ws_.handshake(fmt::format("127.0.0.1:{}", port), target);
  }
  nlohmann::json read() {
    const auto [data, text] = read_message();
    EXPECT_TRUE(text) << "a JSON message is a text message";
    return nlohmann::json::parse(data);
  }
  /// One message's bytes, and whether it came as a text message (else binary).
  std::pair<std::string, bool> read_message() {
    beast::flat_buffer buffer;
    ws_.read(buffer);
    return {beast::buffers_to_string(buffer.data()), ws_.got_text()};
  }
  websocket::stream<Tcp::socket>& ws() { return ws_; }

 private:
  asio::io_context ioc_;
  websocket::stream<Tcp::socket> ws_;
};

void wait_for_clients(const LiveServer& server, std::uint64_t n) {
  poll_until(2000, [&] { return server.counters().stream_clients >= n; });
  ASSERT_EQ(server.counters().stream_clients, n);
}

TEST(LiveServer, StreamsRowsAtTheAskedRateOfSessionTime) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  StreamClient ten(server.port(), "/api/stream?rate=10");
  StreamClient fifty(server.port(), "/api/stream");  // the default: 50 rows/s
  wait_for_clients(server, 2);

  const auto result = watched_session(server, signals, "live_stream", 8.0);
  ASSERT_EQ(result.outcome, SessionOutcome::kCompleted);
  const auto c = server.counters();
  ASSERT_EQ(c.ring_dropped, 0u) << "the session's rows fit the ring: all reach the clients";
  ASSERT_EQ(c.client_rows_dropped, 0u);

  const auto csv = testing::read_csv(result.folder / "session.csv");
  std::map<std::uint64_t, std::size_t> csv_row;
  for (std::size_t i = 0; i < csv.rows.size(); ++i)
    csv_row[static_cast<std::uint64_t>(csv.number(i, "step"))] = i;

  const double last_t = csv.number(csv.rows.size() - 1, "t_s");
  auto collect = [&](StreamClient& client, double rate) {
    // A client gets the first row of each 1/rate slot of session time: read until the last
    // slot's.
    const auto last_slot = static_cast<long>(std::floor(last_t * rate + 1e-6));
    std::vector<nlohmann::json> rows;
    while (rows.empty() || static_cast<long>(std::floor(rows.back()["t_s"].get<double>() * rate +
                                                        1e-6)) < last_slot) {
      const auto m = client.read();
      EXPECT_EQ(m["dropped"].get<std::uint64_t>(), 0u);
      for (const auto& r : m["rows"]) rows.push_back(r);
    }
    return rows;
  };
  for (auto* client : {&ten, &fifty}) {
    const double rate = client == &ten ? 10.0 : 50.0;
    const auto rows = collect(*client, rate);
    ASSERT_FALSE(rows.empty());
    std::map<long, int> per_second;
    std::uint64_t last_step = 0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto step = rows[i]["step"].get<std::uint64_t>();
      if (i > 0) {
        EXPECT_GT(step, last_step) << "none reordered";
      }
      last_step = step;
      ++per_second[static_cast<long>(std::floor(rows[i]["t_s"].get<double>()))];
      // The same values as session.csv's row of that step.
      ASSERT_TRUE(csv_row.count(step)) << step;
      const std::size_t k = csv_row[step];
      // session.csv keeps 9 significant digits: half a unit of the 9th is its rounding.
      const auto csv_tolerance = [](double v) { return 5e-9 * std::max(1.0, std::abs(v)); };
      const double est = csv.number(k, "est_angle_rad"), u = csv.number(k, "u_cmd_nm");
      EXPECT_NEAR(rows[i]["est_angle_rad"].get<double>(), est, csv_tolerance(est));
      EXPECT_NEAR(rows[i]["u_cmd_nm"].get<double>(), u, csv_tolerance(u));
      EXPECT_EQ(rows[i]["state"].get<std::string>(), csv.text(k, "state"));
    }
    // Every whole second of session time but the last (cut by the session's end).
    const long last_second = per_second.rbegin()->first;
    int seconds = 0;
    for (const auto& [second, count] : per_second) {
      if (second < 0 || second >= last_second) continue;
      EXPECT_NEAR(count, rate, 1.0) << "second " << second << " at " << rate << " rows/s";
      ++seconds;
    }
    EXPECT_GE(seconds, 6) << "session time runs from 0 to 6 s + spool-down";
    std::cout << fmt::format("stream at {} rows/s: {} rows over {} whole seconds\n", rate,
                             rows.size(), seconds);
  }
}

// A little-endian integer of `bytes` bytes at `at` of a binary message.
std::uint64_t le(const std::string& m, std::size_t at, int bytes) {
  std::uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i)
    v = (v << 8) | static_cast<unsigned char>(m[at + static_cast<std::size_t>(i)]);
  return v;
}

TEST(LiveServer, TheBinaryFormCarriesTheJsonFormsRowsBitForBitInUnderHalfTheBytes) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  // Every row (the loop's 50 Hz is below the asked rate), in both forms side by side.
  StreamClient binary(server.port(), "/api/stream?rate=1000&format=binary");
  StreamClient json(server.port(), "/api/stream?rate=1000&format=json");
  wait_for_clients(server, 2);
  const auto result = watched_session(server, signals, "live_binary", 8.0);
  ASSERT_EQ(result.outcome, SessionOutcome::kCompleted);
  const auto csv = testing::read_csv(result.folder / "session.csv");
  const std::uint64_t last_step =
      static_cast<std::uint64_t>(csv.number(csv.rows.size() - 1, "step"));

  // The layout first, as a text message.
  const auto [first, first_text] = binary.read_message();
  ASSERT_TRUE(first_text);
  const auto layout = nlohmann::json::parse(first);
  EXPECT_EQ(layout["format"], "binary");
  EXPECT_EQ(layout["version"], 1);
  const auto header_bytes = layout["header_bytes"].get<std::size_t>();
  const auto row_bytes = layout["row_bytes"].get<std::size_t>();
  EXPECT_EQ(header_bytes % 8, 0u) << "rows start 8-byte aligned";
  EXPECT_EQ(row_bytes % 8, 0u);
  const auto fields = layout["fields"].get<std::vector<std::string>>();
  const auto states = layout["states"].get<std::vector<std::string>>();
  ASSERT_EQ(row_bytes, 16 + 8 * fields.size());
  EXPECT_EQ(states.front(), "idle");
  EXPECT_NE(std::find(states.begin(), states.end(), "closed_loop"), states.end());

  std::vector<nlohmann::json> decoded;
  std::size_t binary_bytes = 0;
  while (decoded.empty() || decoded.back()["step"].get<std::uint64_t>() < last_step) {
    const auto [m, text] = binary.read_message();
    ASSERT_FALSE(text) << "rows come as binary messages";
    ASSERT_GE(m.size(), header_bytes);
    ASSERT_EQ(m.substr(0, 4), "AXR1");
    const auto n = le(m, 4, 4);
    ASSERT_EQ(m.size(), header_bytes + n * row_bytes) << "the count says the message's length";
    EXPECT_EQ(le(m, 8, 8), 0u) << "none dropped for this client";
    EXPECT_EQ(le(m, 16, 8), 0u) << "none dropped by the ring";
    binary_bytes += m.size();
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t at = header_bytes + i * row_bytes;
      nlohmann::json r;
      r["step"] = le(m, at, 8);
      const auto state = le(m, at + 8, 1);
      ASSERT_LT(state, states.size());
      r["state"] = states[state];
      r["u_sat"] = (le(m, at + 9, 1) & 1u) != 0;
      EXPECT_EQ(le(m, at + 10, 6), 0u) << "the padding is zero";
      for (std::size_t f = 0; f < fields.size(); ++f) {
        const double v = std::bit_cast<double>(le(m, at + 16 + 8 * f, 8));
        r[fields[f]] = std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
      }
      decoded.push_back(std::move(r));
    }
  }
  std::vector<nlohmann::json> from_json;
  std::size_t json_bytes = 0;
  while (from_json.empty() || from_json.back()["step"].get<std::uint64_t>() < last_step) {
    const auto [m, text] = json.read_message();
    ASSERT_TRUE(text);
    json_bytes += m.size();
    const auto batch = nlohmann::json::parse(m);  // named: the loop below reads into it
    for (const auto& r : batch["rows"]) from_json.push_back(r);
  }

  ASSERT_EQ(decoded.size(), csv.rows.size()) << "every row of the session, once";
  ASSERT_EQ(from_json.size(), decoded.size());
  for (std::size_t i = 0; i < decoded.size(); ++i) {
    // The JSON form's numbers are shortest round-trip: equal doubles mean the same bits.
    ASSERT_EQ(decoded[i], from_json[i]) << "row " << i;
    EXPECT_EQ(decoded[i]["step"].get<double>(), csv.number(i, "step")) << "in order, none missing";
    EXPECT_EQ(decoded[i]["state"], csv.text(i, "state"));
    for (const char* name : {"est_angle_rad", "meas_angle_rad", "u_cmd_nm", "err_meas_rad"}) {
      const double v = decoded[i][name].get<double>();
      EXPECT_NEAR(v, csv.number(i, name), 1e-8 * std::max(1.0, std::abs(v)))
          << name << " row " << i << " (session.csv keeps 9 digits)";
    }
  }
  const double per_row_binary =
      static_cast<double>(binary_bytes) / static_cast<double>(decoded.size());
  const double per_row_json =
      static_cast<double>(json_bytes) / static_cast<double>(from_json.size());
  EXPECT_LT(per_row_binary * 2.0, per_row_json) << "compact: well under half of JSON's bytes";
  std::cout << fmt::format("stream bytes a row: binary {:.1f}, JSON {:.1f} ({} rows)\n",
                           per_row_binary, per_row_json, decoded.size());
}

TEST(LiveServer, RefusesAStreamFormItDoesNotHaveAndAMissingPlottingLibrary) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const std::map<std::string, std::string> upgrade = {
      {"Connection", "Upgrade"},
      {"Upgrade", "websocket"},
      {"Sec-WebSocket-Version", "13"},
      {"Sec-WebSocket-Key", "dGhlIHNhbXBsZSBub25jZQ=="}};
  const auto xml = request(server.port(), http::verb::get, "/api/stream?format=xml", upgrade);
  EXPECT_EQ(xml.status, 400);
  EXPECT_NE(xml.body.find("format 'xml' must be json or binary"), std::string::npos) << xml.body;
  const auto slow = request(server.port(), http::verb::get, "/api/stream?rate=0", upgrade);
  EXPECT_EQ(slow.status, 400);
  EXPECT_NE(slow.body.find("rate '0' must be a number in [0.1,"), std::string::npos) << slow.body;
  EXPECT_EQ(server.counters().stream_clients, 0u);

  // Without Debian's libjs-dygraphs the page could not plot: refused when the server starts
  // (before any session), naming the file and the package.
  auto o = loopback_any_port();
  o.plot_library_dir = testing::fresh_dir("live_no_dygraphs");
  std::filesystem::create_directories(o.plot_library_dir);
  try {
    LiveServer without(o, signals);
    ADD_FAILURE() << "started without the plotting library";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find((o.plot_library_dir / "dygraph.min.js").string()), std::string::npos)
        << what;
    EXPECT_NE(what.find("libjs-dygraphs"), std::string::npos) << what;
  }
}

TEST(LiveServer, StopWithoutTheTokenIsRefusedWithItSpoolsDownLikeSigint) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto port = server.port();
  // Long enough that it is still in closed loop whatever this machine's speed.
  auto o = virtual_session("live_stop", 7200.0);
  o.watcher = &server;
  ProcedureResult result;
  std::thread loop([&] { result = run_session(o, signals); });
  const bool closed = wait_for_state(port, "closed_loop");
  EXPECT_TRUE(closed);

  EXPECT_EQ(stop(port, {}).status, 403) << "no token";
  EXPECT_EQ(stop(port, {{"X-Axisbench-Token", "wrong"}}).status, 403);
  EXPECT_EQ(stop(port, {{"X-Axisbench-Token", server.token() + "0"}}).status, 403);
  const auto foreign =
      stop(port, {{"X-Axisbench-Token", server.token()}, {"Origin", "http://evil.example"}});
  EXPECT_EQ(foreign.status, 403) << "a page of another origin, even one that learned the token";
  EXPECT_NE(foreign.body.find("Origin 'http://evil.example'"), std::string::npos)
      << "the answer blames the Origin, not the token: " << foreign.body;
  EXPECT_EQ(foreign.body.find("token"), std::string::npos) << foreign.body;
  EXPECT_EQ(server.counters().stop_refused, 4u);
  EXPECT_EQ(server.counters().origin_refused, 1u);
  EXPECT_EQ(signals.stops.load(), 0);
  const double t_before = status_of(port)["t_s"].get<double>();
  bool went_on = false;
  for (int i = 0; i < 3000 && !went_on; ++i) {
    const auto s = status_of(port);
    went_on = s["state"] == "closed_loop" && s["t_s"].get<double>() > t_before;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_TRUE(went_on) << "the session goes on in closed loop";

  const auto accepted = stop(port, {{"X-Axisbench-Token", server.token()},
                                    {"Origin", fmt::format("http://127.0.0.1:{}", port)}});
  EXPECT_EQ(accepted.status, 200);
  loop.join();
  EXPECT_EQ(server.counters().stop_requests, 1u);
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
  const auto json = testing::read_json(result.folder / "session.json");
  EXPECT_EQ(json["end_state"], "disarmed");
  EXPECT_TRUE(json["operator_stop"].get<bool>());
  EXPECT_EQ(json["stop_signal"], "stop request");
  EXPECT_TRUE(json["abort_reason"].is_null()) << "a controlled spool-down, not an abort";
  const auto csv = testing::read_csv(result.folder / "session.csv");
  bool spooled_down = false;
  for (std::size_t i = 0; i < csv.rows.size(); ++i)
    spooled_down = spooled_down || csv.text(i, "state") == "spool_down";
  EXPECT_TRUE(spooled_down);
  EXPECT_LT(csv.number(csv.rows.size() - 1, "t_s"), 7200.0) << "stopped early";
}

// The live server as the session's watcher, but the loop's first spool-down row waits (bounded)
// until the test lets it go: on the virtual clock a whole spool-down (or, with the rig coasting
// on zero torque, a tilt abort: CI's ASan stage saw one 1.3 s into it) can pass between two HTTP
// requests, so "the second press finds it spooling down" must not be left to the scheduler.
class SpoolDownGate final : public SessionWatcher, private RowSink {
 public:
  explicit SpoolDownGate(LiveServer& server) : server_(server) {}
  RowSink& row_sink() override { return *this; }
  void session_started(const std::filesystem::path& dir, const Config& config) override {
    server_.session_started(dir, config);
  }
  nlohmann::json counters_json() const override { return server_.counters_json(); }
  void session_finished() override { server_.session_finished(); }
  void open() { open_.store(true); }
  bool held() const { return held_.load(); }

 private:
  void on_row(const SessionRow& row) override {
    server_.row_sink().on_row(row);
    if (row.state != SessionState::kSpoolDown || held_.exchange(true)) return;
    poll_until(4000, [&] { return open_.load(); });
  }
  LiveServer& server_;
  std::atomic<bool> open_{false}, held_{false};
};

TEST(LiveServer, TwoStopsZeroAtOnceLikeTheSecondSigint) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto port = server.port();
  SpoolDownGate gate(server);
  auto o = virtual_session("live_stop_twice", 7200.0, {"session.spool_down_s=30"});
  o.watcher = &gate;
  ProcedureResult result;
  std::thread loop([&] { result = run_session(o, signals); });
  EXPECT_TRUE(wait_for_state(port, "closed_loop"));
  const std::map<std::string, std::string> token{{"X-Axisbench-Token", server.token()}};
  EXPECT_EQ(stop(port, token).status, 200);
  // The second press while the loop is held in its first spool-down step.
  EXPECT_TRUE(poll_until(4000, [&] { return gate.held(); }))
      << "the first stop started a spool-down";
  const auto second = stop(port, token);
  gate.open();
  loop.join();
  EXPECT_EQ(second.status, 200);
  EXPECT_EQ(server.counters().stop_requests, 2u);
  EXPECT_EQ(result.outcome, SessionOutcome::kAborted);
  EXPECT_NE(result.reason.find("second stop signal"), std::string::npos) << result.reason;
  const auto json = testing::read_json(result.folder / "session.json");
  EXPECT_EQ(json["end_state"], "aborted");
  EXPECT_TRUE(json["operator_stop"].get<bool>());
  const auto csv = testing::read_csv(result.folder / "session.csv");
  std::size_t spool_down_rows = 0;
  for (std::size_t i = 0; i < csv.rows.size(); ++i)
    spool_down_rows += csv.text(i, "state") == "spool_down" ? 1u : 0u;
  EXPECT_LE(spool_down_rows, 2u) << "the second stop zeroes at the next step, not after 30 s";
}

TEST(LiveServer, AStalledClientCostsTheLoopNothing) {
  OperatorSignals signals;
  LiveOptions lo = loopback_any_port();
  lo.client_queue_bytes = 256 * 1024;
  LiveServer server(lo, signals);
  // A client that asks for every row, then never reads: its socket buffers fill, then its queue.
  asio::io_context ioc;
  websocket::stream<Tcp::socket> stalled(ioc);
  auto& socket = beast::get_lowest_layer(stalled);
  socket.open(Tcp::v4());
  socket.set_option(asio::socket_base::receive_buffer_size(4096));
  socket.connect({asio::ip::make_address("127.0.0.1"), server.port()});
  stalled.handshake(fmt::format("127.0.0.1:{}", server.port()), "/api/stream?rate=100000");
  wait_for_clients(server, 1);

  // 1 ms steps for 30 s of session time: some 35 000 rows, megabytes of JSON.
  // (The 1 ms settings of docs/performance.md: a 500 Hz IMU; the default bandwidths give the
  // gains for that step.)
  auto o = virtual_session(
      "live_stalled", 30.0,
      {"control.step_s=0.001", "imu.rate_hz=500", "safety.still_rate_limit_rad_s=0.08"});
  o.profile_spec = "hold:value=0";
  o.watcher = &server;
  const auto result = run_session(o, signals);
  wait_drained(server);
  const auto c = server.counters();
  const auto json = testing::read_json(result.folder / "session.json");
  const auto steps = json["counters"]["steps"].get<std::uint64_t>();
  std::cout << fmt::format(
      "stalled client: {} steps; ring: {} pushed, {} dropped; client: {} rows queued, {} "
      "dropped\n",
      steps, c.rows_pushed, c.ring_dropped, c.client_rows_sent, c.client_rows_dropped);
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
  EXPECT_GT(steps, 30000u);
  // Every step went through the loop and was offered to the ring, which returned each time.
  EXPECT_EQ(c.rows_pushed + c.ring_dropped, steps);
  // Every step is in the record: the recorder lost nothing.
  EXPECT_EQ(json["counters"]["rows_written"].get<std::uint64_t>(), steps);
  EXPECT_EQ(json["counters"]["rows_dropped"].get<std::uint64_t>(), 0u);
  EXPECT_EQ(json["counters"]["overruns"].get<std::uint64_t>(), 0u);
  // What the client could not take was dropped and counted, not waited for.
  EXPECT_GT(c.client_rows_dropped, 0u);
  // session.json takes the counters as the session ends, before the last rows are drained.
  EXPECT_EQ(json["counters"]["live"]["rows_pushed"].get<std::uint64_t>() +
                json["counters"]["live"]["ring_dropped"].get<std::uint64_t>(),
            steps);
  EXPECT_LE(json["counters"]["live"]["client_rows_dropped"].get<std::uint64_t>(),
            c.client_rows_dropped);
  EXPECT_EQ(c.client_rows_sent + c.client_rows_dropped, c.rows_seen)
      << "each row the server saw was either queued to the client or counted as dropped";
}

TEST(LiveServer, ShowsTheTrialsOfATuneAndTheirGains) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto plan = parse_tune_plan(R"(
[manoeuvre]
profile = "square:low=0,high=0.1,period=4"
duration_s = 4.0
hold_s = 1.0
[limits]
max_error_rad = 0.05
[[candidate]]
name = "table1"
[[candidate]]
name = "softer"
feedback_gamma = [0.2, 0.2, 0.2]
)",
                                    "plan.toml");
  auto o = virtual_session("live_tune", 5.0);
  o.watcher = &server;
  // Table 1 is below the default minimum margins (GM 1.54, PM 32.5 deg: docs/design.md); this
  // test is about the page, not the pre-check.
  o.config.design.min_gain_margin = 1.25;
  o.config.design.min_phase_margin_deg = 25.0;
  ASSERT_EQ(run_tune(plan, o, signals).outcome, SessionOutcome::kCompleted);
  wait_drained(server);
  const auto status = status_of(server.port());
  ASSERT_TRUE(status.contains("tune")) << status.dump();
  const auto& tune = status["tune"];
  ASSERT_EQ(tune["trials"].size(), 2u);
  EXPECT_EQ(tune["trials"][1]["name"], "softer");
  EXPECT_EQ(tune["trials"][1]["control"]["feedback_gamma"], nlohmann::json({0.2, 0.2, 0.2}));
  // Each trial's start and end (a hold), in order, none lost.
  std::vector<int> order;
  for (const auto& e : tune["timeline"]) order.push_back(e["trial"].get<int>());
  EXPECT_EQ(order, (std::vector<int>{0, -1, 1, -1}));
  EXPECT_EQ(tune["current"], -1);
  EXPECT_EQ(tune["changes_dropped"], 0);
}

// ---------------------------------------------------------------------------------------------
// Hostile clients ("bad input"): malformed HTTP, very long headers, a WebSocket that
// never reads, 1 000 connections opened and held. The server answers or closes; the loop never
// notices. Every wait below is bounded by a count of polls or a socket timeout, and what is
// asserted is a status code or a counter, never how long something took.

// A raw TCP connection to the server on loopback (POSIX sockets: bytes exactly as given, which
// Beast's own writer would refuse to produce). Reads give up after kRawTimeout, so a server that
// never answers fails the test instead of hanging it.
class RawConnection {
 public:
  explicit RawConnection(std::uint16_t port, int receive_buffer = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) throw std::runtime_error(fmt::format("socket: {}", std::strerror(errno)));
    timeval timeout{};
    timeout.tv_sec = kRawTimeout;
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
    ::setsockopt(fd_, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof timeout);
    if (receive_buffer > 0)
      ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer, sizeof receive_buffer);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(port);
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0) {
      const int e = errno;
      ::close(fd_);
      throw std::runtime_error(fmt::format("connect: {}", std::strerror(e)));
    }
  }
  ~RawConnection() { ::close(fd_); }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  /// Sends all of `bytes`; false when the server closed (or reset) the connection first.
  bool send_all(std::string_view bytes) {
    while (!bytes.empty()) {
      const auto n = ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL);
      if (n <= 0) return false;
      bytes.remove_prefix(static_cast<std::size_t>(n));
    }
    return true;
  }

  enum class End { kClosed, kReset, kTimedOut };
  /// Everything the server sends until it closes the connection, and how it ended.
  std::pair<std::string, End> read_to_end() {
    std::string got;
    char buffer[4096];
    while (true) {
      const auto n = ::recv(fd_, buffer, sizeof buffer, 0);
      if (n > 0) {
        got.append(buffer, static_cast<std::size_t>(n));
        continue;
      }
      if (n == 0) return {got, End::kClosed};
      return {got, errno == EAGAIN || errno == EWOULDBLOCK ? End::kTimedOut : End::kReset};
    }
  }

 private:
  static constexpr int kRawTimeout = 30;
  int fd_ = -1;
};

// The status code of the first response in `raw` ("HTTP/1.1 400 Bad Request..."), or 0.
int status_of_raw(const std::string& raw) {
  if (raw.rfind("HTTP/1.1 ", 0) != 0 || raw.size() < 12) return 0;
  return std::atoi(raw.substr(9, 3).c_str());
}

// Sends `bytes` on a fresh connection and reads until the server closes it.
std::pair<int, RawConnection::End> send_raw(std::uint16_t port, const std::string& bytes) {
  RawConnection c(port);
  c.send_all(bytes);
  const auto [raw, end] = c.read_to_end();
  return {status_of_raw(raw), end};
}

std::string long_header_request(std::uint16_t port, std::size_t header_bytes) {
  return fmt::format("GET / HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nX-Long: {}\r\n\r\n", port,
                     std::string(header_bytes, 'a'));
}

// A WebSocket upgrade of `target` as a browser sends it, with `extra` header lines (each ending
// in \r\n).
std::string upgrade_request(std::uint16_t port, const std::string& target,
                            const std::string& extra = "") {
  return fmt::format(
      "GET {} HTTP/1.1\r\nHost: 127.0.0.1:{}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{}\r\n",
      target, port, extra);
}

// The body of the first response in `raw`.
std::string body_of_raw(const std::string& raw) {
  const auto end = raw.find("\r\n\r\n");
  return end == std::string::npos ? std::string() : raw.substr(end + 4);
}

// Opens `n` connections to be held; raises this process's open-file limit when it is too low
// for them (a Debian login's soft limit is 1024; the hard limit is far above).
std::vector<std::unique_ptr<RawConnection>> hold_connections(std::uint16_t port, int n) {
  rlimit limit{};
  getrlimit(RLIMIT_NOFILE, &limit);
  const rlim_t needed = static_cast<rlim_t>(n) * 2 + 256;  // ours, the server's, the rest
  if (limit.rlim_cur < needed && limit.rlim_max >= needed) {
    limit.rlim_cur = needed;
    setrlimit(RLIMIT_NOFILE, &limit);
  }
  std::vector<std::unique_ptr<RawConnection>> held;
  for (int i = 0; i < n; ++i) held.push_back(std::make_unique<RawConnection>(port));
  return held;
}

TEST(LiveServer, MalformedAndOversizedRequestsAreAnsweredThenClosed) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto port = server.port();
  const std::string host = fmt::format("Host: 127.0.0.1:{}\r\n", port);
  struct Case {
    const char* what;
    std::string bytes;
    int status;
  };
  const std::vector<Case> cases = {
      {"not HTTP at all", "hello server\r\n\r\n", 400},
      {"binary", std::string("\x00\x01\x02\xff\xfe\r\n\r\n", 9), 400},
      {"a bad version", "GET / HTTP/9\r\n" + host + "\r\n", 400},
      {"a space in the target", "GET /a b HTTP/1.1\r\n" + host + "\r\n", 400},
      {"a header without a colon", "GET / HTTP/1.1\r\n" + host + "NoColonHere\r\n\r\n", 400},
      {"two Content-Lengths",
       "POST /api/stop HTTP/1.1\r\n" + host + "Content-Length: 1\r\nContent-Length: 2\r\n\r\nab",
       400},
      {"a Content-Length that is a word",
       "POST /api/stop HTTP/1.1\r\n" + host + "Content-Length: many\r\n\r\n", 400},
      {"a body over the 4 kB limit",
       "POST /api/stop HTTP/1.1\r\n" + host + "Content-Length: 5000\r\n\r\n" +
           std::string(5000, 'x'),
       400},
      {"bad chunked encoding",
       "POST /api/stop HTTP/1.1\r\n" + host +
           "Transfer-Encoding: chunked\r\n\r\nzz\r\nhello\r\n0\r\n\r\n",
       400},
      {"headers just over 8 kB", long_header_request(port, 9000), 431},
  };
  for (const auto& c : cases) {
    const auto [status, end] = send_raw(port, c.bytes);
    EXPECT_EQ(status, c.status) << c.what;
    EXPECT_NE(end, RawConnection::End::kTimedOut) << c.what << ": the server closes";
  }
  EXPECT_EQ(server.counters().bad_requests, cases.size());

  // Headers of 4 MB: the server stops reading at 8 kB, answers 431 and closes; the client may
  // see the answer, or a reset when its unread megabytes are still in flight as it closes.
  {
    RawConnection c(port);
    c.send_all(long_header_request(port, 4u << 20));
    const auto [raw, end] = c.read_to_end();
    EXPECT_NE(end, RawConnection::End::kTimedOut) << "the server closes";
    if (!raw.empty()) {
      EXPECT_EQ(status_of_raw(raw), 431);
    }
  }
  // A stop hidden in a malformed request stops nothing; the server still answers properly.
  EXPECT_EQ(signals.stops.load(), 0);
  EXPECT_EQ(get(port, "/").status, 200);
  EXPECT_EQ(server.counters().stop_requests, 0u);
}

TEST(LiveServer, HostileClientsDuringASessionCostTheLoopNothing) {
  OperatorSignals signals;
  LiveOptions lo = loopback_any_port();
  lo.client_queue_bytes = 64 * 1024;
  LiveServer server(lo, signals);
  const auto port = server.port();
  // Long enough that it is still in closed loop whatever this machine's speed: stopped below.
  auto o = virtual_session("live_hostile", 7200.0);
  o.profile_spec = "hold:value=0";
  o.watcher = &server;
  ProcedureResult result;
  std::thread loop([&] { result = run_session(o, signals); });
  ASSERT_TRUE(wait_for_state(port, "closed_loop"));

  // A WebSocket that asks for every row and never reads.
  RawConnection stalled(port, 4096);
  stalled.send_all(upgrade_request(port, "/api/stream?rate=100000"));
  wait_for_clients(server, 1);

  // Malformed requests and very long headers, a hundred of each.
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(send_raw(port, "\x16\x03\x01 not http\r\n\r\n").first, 400);
    EXPECT_EQ(send_raw(port, long_header_request(port, 9000)).first, 431);
  }
  EXPECT_EQ(server.counters().bad_requests, 200u);

  // 1 000 connections opened and held: the server keeps max_connections open, closing the
  // oldest idle one for each newcomer and counting it; the session's STOP still gets through.
  constexpr int kHeld = 1000;
  poll_until(2000, [&] { return server.counters().connections_open == 1; });
  ASSERT_EQ(server.counters().connections_open, 1u) << "only the stalled WebSocket is left";
  const auto offered = [&server] {
    const auto c = server.counters();
    return c.rows_pushed + c.ring_dropped;  // every step the loop made, taken or not
  };
  const auto steps_before = offered();
  {
    auto held = hold_connections(port, kHeld);
    ASSERT_EQ(held.size(), static_cast<std::size_t>(kHeld));
    const auto cap = static_cast<std::uint64_t>(lo.max_connections);
    LiveCounters c;
    for (int i = 0; i < 4000; ++i) {
      c = server.counters();
      // The stalled WebSocket is one of the cap's connections, and is never the one evicted.
      if (c.connections_evicted + c.connections_refused >= kHeld + 1 - cap &&
          c.connections_open == cap)
        break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_EQ(c.connections_open, cap) << "the cap holds";
    EXPECT_EQ(c.connections_evicted, kHeld + 1 - cap) << "the oldest idle ones made room";
    EXPECT_EQ(c.connections_refused, 0u) << "an idle one could always be closed";
    EXPECT_EQ(c.stream_clients, 1u) << "the WebSocket viewer is kept";
    // An evicted connection is closed by the server: the first one held reads its end.
    EXPECT_EQ(held.front()->read_to_end().second, RawConnection::End::kClosed);
    // And the loop goes on meanwhile: it keeps offering rows to the ring.
    bool advanced = false;
    for (int i = 0; i < 4000 && !advanced; ++i) {
      advanced = offered() > steps_before + 2000;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    EXPECT_TRUE(advanced) << "the session advances while the server is at its cap";
    EXPECT_EQ(signals.stops.load(), 0) << "nothing of this stopped anything";
    // The page's STOP, sent while the 1 000 are held, reaches the session.
    EXPECT_EQ(stop(port, {{"X-Axisbench-Token", server.token()}}).status, 200);
    EXPECT_EQ(signals.stops.load(), 1);
  }
  loop.join();
  wait_drained(server);
  const auto c = server.counters();
  const auto json = testing::read_json(result.folder / "session.json");
  const auto steps = json["counters"]["steps"].get<std::uint64_t>();
  std::cout << fmt::format(
      "hostile: {} steps; {} connections evicted, {} refused, {} bad requests; ring {} pushed, "
      "{} dropped; stalled client {} rows dropped\n",
      steps, c.connections_evicted, c.connections_refused, c.bad_requests, c.rows_pushed,
      c.ring_dropped, c.client_rows_dropped);
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
  EXPECT_EQ(json["end_state"], "disarmed") << "the stop spooled down, nothing aborted";
  EXPECT_TRUE(json["abort_reason"].is_null());
  // Every step recorded, none lost, none late; every step offered to the ring.
  EXPECT_EQ(json["counters"]["rows_written"].get<std::uint64_t>(), steps);
  EXPECT_EQ(json["counters"]["rows_dropped"].get<std::uint64_t>(), 0u);
  EXPECT_EQ(json["counters"]["overruns"].get<std::uint64_t>(), 0u);
  EXPECT_EQ(c.rows_pushed + c.ring_dropped, steps);
  EXPECT_GT(c.client_rows_dropped, 0u) << "the stalled client's rows were dropped, counted";
}

// A page of another site (any page the operator opens) neither watches the session nor learns
// what it streams; a request naming two hosts or two origins is refused, not read by its first.
TEST(LiveServer, AStreamFromAnotherSitesPageOrAHeaderGivenTwiceIsRefused) {
  OperatorSignals signals;
  LiveServer server(loopback_any_port(), signals);
  const auto port = server.port();
  {
    RawConnection evil(port);
    evil.send_all(upgrade_request(port, "/api/stream", "Origin: http://evil.example\r\n"));
    const auto [raw, end] = evil.read_to_end();
    EXPECT_EQ(status_of_raw(raw), 403) << raw;
    EXPECT_NE(body_of_raw(raw).find("Origin 'http://evil.example'"), std::string::npos) << raw;
    EXPECT_EQ(end, RawConnection::End::kClosed);
  }
  EXPECT_EQ(server.counters().origin_refused, 1u);
  EXPECT_EQ(server.counters().stream_clients, 0u);
  {
    // The page's own Origin, and none (not a browser): accepted, and rows come.
    StreamClient own(port, "/api/stream", fmt::format("http://127.0.0.1:{}", port));
    StreamClient plain(port, "/api/stream");
    wait_for_clients(server, 2);
    SessionRow row;
    row.step = 7;
    row.t_s = 0.14;
    server.row_sink().on_row(row);
    EXPECT_EQ(own.read()["rows"][0]["step"], 7);
    EXPECT_EQ(plain.read()["rows"][0]["step"], 7);
  }
  const std::string host = fmt::format("Host: 127.0.0.1:{}\r\n", port);
  const std::string stop_head = "POST /api/stop HTTP/1.1\r\n" + host +
                                "X-Axisbench-Token: " + server.token() +
                                "\r\nContent-Length: 0\r\n";
  struct Case {
    const char* what;
    std::string bytes;
    const char* says;
  };
  const std::vector<Case> cases = {
      {"ours, then another Host",
       "GET /api/status HTTP/1.1\r\n" + host + "Host: evil.example\r\n\r\n", "two Host headers"},
      {"another Host, then ours",
       "GET /api/status HTTP/1.1\r\nHost: evil.example\r\n" + host + "\r\n", "two Host headers"},
      {"a stream with two Hosts", upgrade_request(port, "/api/stream", host), "two Host headers"},
      {"a stop with our Origin, then another",
       stop_head + fmt::format("Origin: http://127.0.0.1:{}\r\n", port) +
           "Origin: http://evil.example\r\n\r\n",
       "two Origin headers"},
  };
  for (const auto& c : cases) {
    RawConnection connection(port);
    connection.send_all(c.bytes);
    const auto [raw, end] = connection.read_to_end();
    EXPECT_EQ(status_of_raw(raw), 400) << c.what << ": " << raw;
    EXPECT_NE(body_of_raw(raw).find(c.says), std::string::npos) << c.what << ": " << raw;
    EXPECT_EQ(end, RawConnection::End::kClosed) << c.what;
  }
  EXPECT_EQ(server.counters().bad_requests, cases.size());
  EXPECT_EQ(signals.stops.load(), 0) << "nothing of this stopped anything";
}

// The stop, or `what` failed, as an answer of status 0 (so that a test that fails says so and
// goes on to end its session).
template <class Ask>
Reply answered(const char* what, Ask ask) {
  try {
    return ask();
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << " was not answered: " << e.what();
    return {};
  }
}

// More viewers than the cap, none of them reading: the oldest make room, the connections left
// to the page still answer the status and take the STOP.
TEST(LiveServer, ViewersThatNeverReadCannotKeepTheStopOut) {
  OperatorSignals signals;
  LiveOptions lo = loopback_any_port();
  lo.client_queue_bytes = 64 * 1024;
  LiveServer server(lo, signals);
  const auto port = server.port();
  // On the real clock: connecting 68 viewers takes ~2 s here and ~2 min under TSan, which on
  // the virtual clock is the whole session (it ended before the STOP). The monitors' limits are
  // the browser test's, for a loop sharing two CPUs with the viewers.
  auto o = virtual_session("live_viewer_cap", 7200.0,
                           {"safety.overrun_late_us=15000", "safety.overrun_budget_s=1.0",
                            "safety.imu_silence_timeout_s=0.5", "safety.esc_silence_timeout_s=1.0",
                            "safety.tracking_error_limit_rad=0.3", "safety.tilt_limit_rad=0.6",
                            "safety.drift_limit_rad=0.5"});  // stopped below
  o.virtual_clock = false;
  o.profile_spec = "hold:value=0";
  o.watcher = &server;
  ProcedureResult result;
  std::thread loop([&] { result = run_session(o, signals); });
  // The real clock's checks, calibration and spool-up: ~6 s (a bound of 60 s, not a figure).
  EXPECT_TRUE(
      poll_until(12000, [&] { return status_of(port).value("state", "") == "closed_loop"; }));
  const auto cap = static_cast<std::uint64_t>(lo.max_connections - LiveOptions::kStopReserve);
  const auto viewers = static_cast<std::uint64_t>(lo.max_connections) + 4;
  {
    std::vector<std::unique_ptr<RawConnection>> held;
    for (std::uint64_t i = 1; i <= viewers; ++i) {
      held.push_back(std::make_unique<RawConnection>(port, 4096));
      held.back()->send_all(upgrade_request(port, "/api/stream?rate=1000"));
      // One at a time: each is a viewer (having closed the oldest) before the next comes.
      const bool taken = poll_until(2000, [&] {
        const auto c = server.counters();
        return c.stream_clients + c.stream_evicted == i;
      });
      if (!taken) {
        ADD_FAILURE() << "viewer " << i << " was not taken";
        break;
      }
    }
    const auto c = server.counters();
    EXPECT_EQ(c.stream_clients, cap);
    EXPECT_EQ(c.stream_evicted, viewers - cap) << "the oldest viewers made room";
    EXPECT_EQ(c.connections_refused, 0u);
    EXPECT_NE(held.front()->read_to_end().second, RawConnection::End::kTimedOut)
        << "the server closed the oldest viewer";
    EXPECT_EQ(answered("the status", [&] { return get(port, "/api/status"); }).status, 200);
    const auto stopped = answered("the stop", [&] {
      return stop(port, {{"X-Axisbench-Token", server.token()},
                         {"Origin", fmt::format("http://127.0.0.1:{}", port)}});
    });
    EXPECT_EQ(stopped.status, 200) << stopped.body;
    EXPECT_EQ(signals.stops.load(), 1);
    if (signals.stops.load() == 0) signals.request_stop(0);  // a failed test ends its session
  }
  loop.join();
  EXPECT_EQ(result.outcome, SessionOutcome::kCompleted) << result.reason;
  const auto json = testing::read_json(result.folder / "session.json");
  EXPECT_EQ(json["end_state"], "disarmed");
  EXPECT_TRUE(json["operator_stop"].get<bool>());
  EXPECT_EQ(json["stop_signal"], "stop request");
  EXPECT_EQ(json["counters"]["live"]["stream_evicted"], viewers - cap);
  EXPECT_EQ(json["counters"]["live"]["stop_requests"], 1u);
}

// Every slot the viewers leave taken by a client that asked for a big file and never reads its
// answer: the STOP closes the oldest of them rather than being shut out.
TEST(LiveServer, AnswersNeverReadCannotKeepTheStopOutEither) {
  const auto dir = testing::fresh_dir("live_big_plot_library");
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "dygraph.min.js") << std::string(8u << 20, 'x');  // beyond socket buffers
  std::ofstream(dir / "dygraph.min.css") << "p {}";
  OperatorSignals signals;
  LiveOptions lo = loopback_any_port();
  lo.plot_library_dir = dir;
  lo.client_queue_bytes = 64 * 1024;
  LiveServer server(lo, signals);
  const auto port = server.port();
  const auto cap = static_cast<std::uint64_t>(lo.max_connections - LiveOptions::kStopReserve);
  const auto all = static_cast<std::uint64_t>(lo.max_connections);
  std::vector<std::unique_ptr<RawConnection>> held;
  for (std::uint64_t i = 0; i < all; ++i) {
    held.push_back(std::make_unique<RawConnection>(port, 4096));
    held.back()->send_all(i < cap ? upgrade_request(port, "/api/stream")
                                  : fmt::format("GET /lib/dygraphs/dygraph.min.js HTTP/1.1\r\n"
                                                "Host: 127.0.0.1:{}\r\n\r\n",
                                                port));
  }
  EXPECT_TRUE(poll_until(2000, [&] { return server.counters().http_requests == all; }));
  EXPECT_EQ(server.counters().stream_clients, cap);
  EXPECT_EQ(server.counters().connections_open, all) << "every slot taken";
  const auto stopped = answered("the stop", [&] {
    return stop(port, {{"X-Axisbench-Token", server.token()}});
  });
  EXPECT_EQ(stopped.status, 200) << stopped.body;
  EXPECT_EQ(signals.stops.load(), 1);
  EXPECT_EQ(server.counters().connections_evicted, 1u) << "one answer never read made room";
  EXPECT_EQ(server.counters().connections_refused, 0u);
  EXPECT_EQ(server.counters().stream_clients, cap) << "no viewer was closed for it";
}

TEST(LiveServer, AStreamViewerCapThatLeavesStopNoConnectionIsRefused) {
  OperatorSignals signals;
  for (const int cap : {-1, 64, 65}) {
    LiveOptions lo = loopback_any_port();
    lo.max_stream_clients = cap;
    try {
      LiveServer server(lo, signals);
      ADD_FAILURE() << "a cap of " << cap << " was taken";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("[1, max_connections - 1 = 63]"), std::string::npos)
          << e.what();
    }
  }
  LiveOptions lo = loopback_any_port();
  lo.max_connections = 8;  // the default reserve would leave viewers none
  EXPECT_THROW(LiveServer(lo, signals), std::invalid_argument);
  lo.max_stream_clients = 7;
  EXPECT_NO_THROW(LiveServer(lo, signals));
}

// ---------------------------------------------------------------------------------------------
// report --serve: finished sessions read-only, through the same server.

TEST(ReportServer, ServesFinishedSessionsReadOnly) {
  auto o = virtual_session("live_report_serve", 8.0);
  OperatorSignals signals;
  const auto result = run_session(o, signals);
  ASSERT_EQ(result.outcome, SessionOutcome::kCompleted);
  const auto& dir = result.folder;
  write_session_report(dir, dir, false);
  ASSERT_TRUE(std::filesystem::exists(dir / "report.md"));
  // A figure (the plotting script's output is not what is tested here: its bytes are).
  const std::string png("\x89PNG\r\n\x1a\n-figure-bytes", 21);
  std::ofstream(dir / "tracking.png", std::ios::binary) << png;
  std::ofstream(dir / "secret.key") << "not served: not a kind of file the report view serves";
  std::filesystem::create_symlink("/etc/hostname", dir / "linked.txt");

  const auto not_a_session = testing::fresh_dir("live_report_empty");
  std::filesystem::create_directories(not_a_session);
  EXPECT_THROW(ReportServer(LiveEndpoint{"127.0.0.1", 0}, {dir, not_a_session}),
               std::invalid_argument)
      << "a folder without session.json is refused";
  ReportServer server(LiveEndpoint{"127.0.0.1", 0}, {dir});
  const auto port = server.port();

  const auto index = get(port, "/");
  EXPECT_EQ(index.status, 200);
  EXPECT_NE(index.body.find(dir.filename().string()), std::string::npos);
  EXPECT_NE(index.body.find("<td>disarmed</td>"), std::string::npos) << "the end state";
  EXPECT_NE(index.body.find("href=\"/s/0/\""), std::string::npos);
  EXPECT_NE(index.body.find("href=\"/s/0/session.csv\""), std::string::npos);

  const auto report = get(port, "/s/0/");
  EXPECT_EQ(report.status, 200);
  EXPECT_EQ(report.content_type, "text/html; charset=utf-8");
  EXPECT_NE(report.body.find("<h1>Session "), std::string::npos) << "report.md rendered";
  EXPECT_NE(report.body.find("<table>"), std::string::npos);
  EXPECT_EQ(report.body.find("| error |"), std::string::npos) << "tables rendered, not raw";

  const auto json = get(port, "/s/0/session.json");
  EXPECT_EQ(json.status, 200);
  EXPECT_EQ(json.content_type, "application/json");
  EXPECT_EQ(json.body, file_text(dir / "session.json"));
  const auto csv = get(port, "/s/0/session.csv");
  EXPECT_EQ(csv.status, 200);
  EXPECT_EQ(csv.body, file_text(dir / "session.csv")) << "the CSV whole";
  EXPECT_EQ(csv.content_disposition,
            "attachment; filename=\"" + dir.filename().string() + "-session.csv\"");
  const auto figure = get(port, "/s/0/tracking.png");
  EXPECT_EQ(figure.status, 200);
  EXPECT_EQ(figure.content_type, "image/png");
  EXPECT_EQ(figure.body, png) << "binary bytes unchanged";

  // Nothing outside the folders, nothing but the kinds of file listed, nothing written.
  for (const char* target :
       {"/s/0/../session.json", "/s/0/..%2fsession.json", "/s/0/%2e%2e/x.json", "/s/1/", "/s/-1/",
        "/s/00x/", "/s/0/missing.json", "/s/0/secret.key", "/s/0/linked.txt", "/s/0/.hidden.json",
        "/s/0/sub/session.json", "/etc/hostname", "/api/status", "/api/session"}) {
    EXPECT_EQ(get(port, target).status, 404) << target;
  }
  EXPECT_EQ(request(port, http::verb::post, "/s/0/").status, 405);
  EXPECT_EQ(request(port, http::verb::post, "/api/stop").status, 405) << "nothing to stop";
  EXPECT_EQ(request(port, http::verb::put, "/s/0/session.json").status, 405);
  EXPECT_EQ(request(port, http::verb::delete_, "/s/0/session.csv").status, 405);
  EXPECT_EQ(request(port, http::verb::get, "/", {}, "evil.example").status, 403);
  // No stream in the report view: the upgrade is answered as a plain request.
  EXPECT_THROW(StreamClient(port, "/api/stream"), boost::system::system_error);
  const auto c = server.counters();
  EXPECT_EQ(c.bad_method, 4u);
  EXPECT_EQ(c.host_refused, 1u);
  EXPECT_EQ(c.stream_clients, 0u);
  EXPECT_EQ(file_text(dir / "session.json"), json.body) << "unchanged";
}

TEST(ReportServer, MarkdownIsEscapedAndOnlyPlainTargetsAreLinked) {
  const auto html = markdown_html(
      "# Title <b>\n\nText with `code` and **bold** & <script>alert(1)</script>.\n\n"
      "| a | b |\n|---|---|\n| 1 | <i> |\n\n- item [doc](report.json)\n"
      "- bad [x](javascript:alert(1)) [y](../../etc/passwd)\n\n![fig](tracking.png)\n\n"
      "    indented <code>\n",
      "/s/3/");
  EXPECT_NE(html.find("<h1>Title &lt;b&gt;</h1>"), std::string::npos) << html;
  EXPECT_NE(html.find("<code>code</code>"), std::string::npos);
  EXPECT_NE(html.find("<b>bold</b> &amp; &lt;script&gt;"), std::string::npos);
  EXPECT_EQ(html.find("<script>"), std::string::npos);
  EXPECT_NE(html.find("<tr><th>a</th><th>b</th></tr>"), std::string::npos);
  EXPECT_NE(html.find("<tr><td>1</td><td>&lt;i&gt;</td></tr>"), std::string::npos);
  EXPECT_NE(html.find("<a href=\"/s/3/report.json\">doc</a>"), std::string::npos);
  EXPECT_EQ(html.find("href=\"javascript"), std::string::npos);
  EXPECT_EQ(html.find("href=\"../"), std::string::npos);
  EXPECT_NE(html.find("<img src=\"/s/3/tracking.png\" alt=\"fig\">"), std::string::npos);
  EXPECT_NE(html.find("<pre>indented &lt;code&gt;\n</pre>"), std::string::npos);
}

}  // namespace
}  // namespace axisbench::bench
