#include "axisbench/dronecan/allocation.hpp"

#include <algorithm>
#include <stdexcept>

namespace axisbench::dronecan {
namespace {

std::string hex_id(const UniqueId& id) {
  constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  for (std::uint8_t b : id) {
    s += kHex[b >> 4U];
    s += kHex[b & 0xFU];
  }
  return s;
}

int hex_digit(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

void check_table(std::span<const AllocationEntry> table) {
  for (std::size_t i = 0; i < table.size(); ++i) {
    if (table[i].node_id == 0 || table[i].node_id > kMaxNodeId) {
      throw std::invalid_argument("allocation table: unique ID " + hex_id(table[i].unique_id) +
                                  " has node ID " + std::to_string(table[i].node_id) +
                                  " (must be 1..127)");
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (table[j].node_id == table[i].node_id) {
        throw std::invalid_argument(
            "allocation table: node ID " + std::to_string(table[i].node_id) + " given to both " +
            hex_id(table[j].unique_id) + " and " + hex_id(table[i].unique_id));
      }
      if (table[j].unique_id == table[i].unique_id) {
        throw std::invalid_argument("allocation table: unique ID " + hex_id(table[i].unique_id) +
                                    " has both node ID " + std::to_string(table[j].node_id) +
                                    " and " + std::to_string(table[i].node_id));
      }
    }
  }
}

}  // namespace

std::string allocation_table_to_text(std::span<const AllocationEntry> table) {
  std::string out = "# unique_id node_id (axisbench allocation table)\n";
  for (const AllocationEntry& e : table) {
    out += hex_id(e.unique_id) + " " + std::to_string(e.node_id) + "\n";
  }
  return out;
}

std::vector<AllocationEntry> allocation_table_from_text(std::string_view text) {
  std::vector<AllocationEntry> table;
  std::size_t line_no = 0;
  while (!text.empty()) {
    const std::size_t end = std::min(text.find('\n'), text.size());
    std::string_view line = text.substr(0, end);
    text.remove_prefix(std::min(end + 1, text.size()));
    ++line_no;
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
    if (line.empty() || line.front() == '#') continue;
    const auto bad = [&](const std::string& why) {
      return std::invalid_argument("allocation table line " + std::to_string(line_no) + ": " + why +
                                   " in \"" + std::string(line) + "\"");
    };
    if (line.size() < 34 || line[32] != ' ') throw bad("expected 32 hex digits, a space, an ID");
    AllocationEntry e;
    for (std::size_t i = 0; i < 16; ++i) {
      const int hi = hex_digit(line[2 * i]);
      const int lo = hex_digit(line[2 * i + 1]);
      if (hi < 0 || lo < 0) throw bad("bad hex digit");
      e.unique_id[i] = static_cast<std::uint8_t>(hi * 16 + lo);
    }
    const std::string_view num = line.substr(33);
    unsigned id = 0;
    if (num.empty() || num.size() > 3) throw bad("bad node ID");
    for (char c : num) {
      if (c < '0' || c > '9') throw bad("bad node ID");
      id = id * 10U + static_cast<unsigned>(c - '0');
    }
    if (id == 0 || id > kMaxNodeId) throw bad("node ID must be 1..127");
    e.node_id = static_cast<std::uint8_t>(id);
    table.push_back(e);
  }
  check_table(table);
  return table;
}

// --- server -------------------------------------------------------------------------------------

AllocationServer::AllocationServer(AllocationServerConfig config,
                                   std::span<const AllocationEntry> table)
    : config_(config), table_(table.begin(), table.end()) {
  if (config_.own_node_id == 0 || config_.own_node_id > kMaxNodeId) {
    throw std::invalid_argument("allocation server: own node ID must be 1..127, got " +
                                std::to_string(config_.own_node_id));
  }
  if (config_.min_node_id == 0 || config_.max_node_id > kMaxNodeId ||
      config_.min_node_id > config_.max_node_id) {
    throw std::invalid_argument("allocation server: node ID range " +
                                std::to_string(config_.min_node_id) + ".." +
                                std::to_string(config_.max_node_id) + " is not within 1..127");
  }
  check_table(table_);
  table_.reserve(kMaxNodeId + 1U);
}

bool AllocationServer::is_free(std::uint8_t id) const noexcept {
  if (id < config_.min_node_id || id > config_.max_node_id || id == config_.own_node_id) {
    return false;
  }
  if (config_.static_nodes.test(id) || seen_.test(id)) return false;
  return std::none_of(table_.begin(), table_.end(),
                      [&](const AllocationEntry& e) { return e.node_id == id; });
}

std::optional<std::uint8_t> AllocationServer::find_free(std::uint8_t preferred) const noexcept {
  // findFreeNodeID() of 1.Allocation.uavcan, within the configured range.
  const int top = config_.max_node_id;
  const int start = preferred > 0 ? std::min<int>(preferred, top) : top;
  for (int c = start; c <= top; ++c) {
    if (is_free(static_cast<std::uint8_t>(c))) return static_cast<std::uint8_t>(c);
  }
  for (int c = start; c > 0; --c) {
    if (is_free(static_cast<std::uint8_t>(c))) return static_cast<std::uint8_t>(c);
  }
  return std::nullopt;
}

std::optional<std::uint8_t> AllocationServer::allocate(std::uint8_t preferred) noexcept {
  if (const auto known = lookup(query_)) {
    if (config_.static_nodes.test(*known) || seen_.test(*known)) {
      ++counters_.conflicts;
      conflict_ = AllocationConflict{query_, *known, config_.static_nodes.test(*known)};
      return std::nullopt;
    }
    return known;
  }
  const auto id = find_free(preferred);
  if (!id) {
    ++counters_.no_free_id;
    return std::nullopt;
  }
  table_.push_back(AllocationEntry{query_, *id});  // capacity reserved: no allocation
  ++generation_;
  ++counters_.new_entries;
  return id;
}

Allocation AllocationServer::echo(std::uint8_t node_id) const noexcept {
  Allocation a;
  a.node_id = node_id;
  a.first_part_of_unique_id = false;
  std::copy_n(query_.begin(), query_len_, a.unique_id.begin());
  a.unique_id_count = static_cast<std::uint8_t>(query_len_);
  return a;
}

std::optional<std::uint8_t> AllocationServer::lookup(const UniqueId& unique_id) const noexcept {
  for (const AllocationEntry& e : table_) {
    if (e.unique_id == unique_id) return e.node_id;
  }
  return std::nullopt;
}

void AllocationServer::note_node_seen(std::uint8_t node_id) noexcept {
  if (node_id > 0 && node_id <= kMaxNodeId) seen_.set(node_id);
}

std::optional<Allocation> AllocationServer::on_allocation(const Allocation& msg,
                                                          std::uint8_t source_node,
                                                          std::uint64_t now_us) noexcept {
  if (source_node != 0) {
    // Another allocator on the bus is a configuration error (pydronecan ignores it too).
    ++counters_.other_allocator;
    return std::nullopt;
  }
  ++counters_.requests;
  if (query_len_ != 0 && now_us > query_us_ && now_us - query_us_ > config_.followup_timeout_us) {
    ++counters_.query_timeouts;
    query_len_ = 0;
  }
  const std::span<const std::uint8_t> part = msg.unique_id_bytes();
  if (msg.first_part_of_unique_id) {
    if (part.size() != Allocation::kMaxUniqueIdInRequest) {
      ++counters_.malformed;
      return std::nullopt;
    }
    if (query_len_ != 0 && !std::equal(part.begin(), part.end(), query_.begin())) {
      ++counters_.unique_id_changed;  // a second node, or a node whose ID changed: start over
    }
    ++counters_.first_stage;
    query_ = UniqueId{};
    std::copy(part.begin(), part.end(), query_.begin());
    query_len_ = part.size();
    query_us_ = now_us;
    return echo(0);
  }
  if (part.size() == 6 && query_len_ == 6) {
    ++counters_.second_stage;
    std::copy(part.begin(), part.end(), query_.begin() + 6);
    query_len_ = 12;
    query_us_ = now_us;
    return echo(0);
  }
  if (part.size() == 4 && query_len_ == 12) {
    ++counters_.third_stage;
    std::copy(part.begin(), part.end(), query_.begin() + 12);
    query_len_ = 16;
    const auto id = allocate(msg.node_id);
    std::optional<Allocation> reply;
    if (id) {
      ++counters_.allocated;
      reply = echo(*id);
    }
    query_len_ = 0;  // pydronecan resets only on success; a refused node starts over anyway
    return reply;
  }
  if (part.size() > Allocation::kMaxUniqueIdInRequest) {
    ++counters_.malformed;
  } else {
    ++counters_.out_of_sequence;
  }
  return std::nullopt;
}

// --- client -------------------------------------------------------------------------------------

AllocationClient::AllocationClient(AllocationClientConfig config, std::uint64_t now_us)
    : config_(config), rng_(config.random_seed == 0 ? 0x9E3779B97F4A7C15ULL : config.random_seed) {
  if (config_.preferred_node_id > kMaxNodeId) {
    throw std::invalid_argument("allocation client: preferred node ID must be 0..127, got " +
                                std::to_string(config_.preferred_node_id));
  }
  restart_timer(now_us);
}

std::uint64_t AllocationClient::random_below(std::uint64_t bound) noexcept {
  // xorshift64: deterministic for tests, spread enough to break request collisions.
  rng_ ^= rng_ << 13U;
  rng_ ^= rng_ >> 7U;
  rng_ ^= rng_ << 17U;
  return bound == 0 ? 0 : rng_ % bound;
}

void AllocationClient::restart_timer(std::uint64_t now_us) noexcept {
  // AP_Periph: MIN_REQUEST_PERIOD_MS + random * MAX_FOLLOWUP_DELAY_MS.
  next_request_us_ =
      now_us + Allocation::kMinRequestPeriodUs + random_below(Allocation::kMaxFollowupDelayUs + 1U);
}

std::optional<Allocation> AllocationClient::poll(std::uint64_t now_us) noexcept {
  if (node_id_ || now_us < next_request_us_) return std::nullopt;
  restart_timer(now_us);
  Allocation a;
  a.node_id = config_.preferred_node_id;
  a.first_part_of_unique_id = offset_ == 0;
  const std::size_t n =
      std::min(Allocation::kMaxUniqueIdInRequest, config_.unique_id.size() - offset_);
  std::copy_n(config_.unique_id.begin() + static_cast<std::ptrdiff_t>(offset_), n,
              a.unique_id.begin());
  a.unique_id_count = static_cast<std::uint8_t>(n);
  offset_ = 0;  // AP_Periph: "preparing for timeout"; a response moves it again
  ++counters_.requests;
  return a;
}

void AllocationClient::on_allocation(const Allocation& msg, std::uint8_t source_node,
                                     std::uint64_t now_us) noexcept {
  if (node_id_) return;
  restart_timer(now_us);  // rule C
  if (source_node == 0) {
    ++counters_.other_allocatees;
    offset_ = 0;
    return;
  }
  const std::span<const std::uint8_t> got = msg.unique_id_bytes();
  if (got.empty() || !std::equal(got.begin(), got.end(), config_.unique_id.begin())) {
    ++counters_.mismatches;
    offset_ = 0;
    return;
  }
  if (got.size() < config_.unique_id.size()) {
    ++counters_.confirmations;
    offset_ = got.size();
    next_request_us_ -= Allocation::kMinRequestPeriodUs;  // rule D: only the followup delay
    return;
  }
  if (msg.node_id != 0) node_id_ = msg.node_id;  // rule E
}

}  // namespace axisbench::dronecan
