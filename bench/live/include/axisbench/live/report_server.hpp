#pragma once
// `axisbench report --serve DIR... [ADDR:]PORT`: finished sessions' reports, figures,
// session.json and CSV, read-only, for looking at them from another machine. It is the live
// view's server (LiveServer with LiveOptions::report_dirs): the same connection cap, header and
// body limits, Host rule and counters; no stream, no status, nothing to stop.
//
//   GET /          an index of the sessions: folder, kind, controller, end state, links
//   GET /s/N/      session N's report.md as HTML (images and links to the folder's files);
//                  a note and the links when the folder has no report.md yet
//   GET /s/N/FILE  a file of folder N: .png, .json, .md, .toml, .txt, .log, and .csv as a
//                  download; only regular files directly in the folder (no symlink, no
//                  subfolder), named with letters, digits, '.', '_', '-'; 413 above 256 MB
//
// Anything else is 404; any method but GET 405.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "axisbench/live/live_server.hpp"

namespace axisbench::bench {

class ReportServer {
 public:
  /// Checks that every folder holds a session.json (std::invalid_argument naming the first that
  /// does not), then listens as LiveServer does (a port in use refused the same way).
  ReportServer(const LiveEndpoint& endpoint, std::vector<std::filesystem::path> dirs);

  std::uint16_t port() const { return server_.port(); }
  std::string url() const { return server_.url(); }
  LiveCounters counters() const { return server_.counters(); }

 private:
  static LiveOptions options_for(const LiveEndpoint& endpoint,
                                 std::vector<std::filesystem::path> dirs);
  OperatorSignals no_stops_;  // LiveServer's; no route of the report view reaches it
  LiveServer server_;
};

/// report.md as an HTML fragment: headings, paragraphs, `- ` lists, pipe tables, fenced or
/// indented code, and inline images, links, `code` and **bold**. Every text is HTML-escaped; an
/// image or link to a plain file name points to `file_prefix` + name; other targets are kept
/// only when they are http(s) or a fragment (#...), else shown as text.
std::string markdown_html(std::string_view markdown, std::string_view file_prefix);

}  // namespace axisbench::bench
