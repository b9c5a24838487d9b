#pragma once
// The bench node's view of the bus for session.json: every node seen (ID, how it got it, name,
// versions, unique ID, health, role) and the counters of allocation, service calls and bad
// input. Built after the loop (it allocates).

#include <nlohmann/json.hpp>

#include "axisbench/rigbus/bench_node.hpp"

namespace axisbench::bench {

/// {"nodes": [...], "counters": {...}}: the "dronecan" object of session.json, read back by
/// `axisbench report` (bus section).
nlohmann::json dronecan_json(const rigbus::BenchNode& node);

}  // namespace axisbench::bench
