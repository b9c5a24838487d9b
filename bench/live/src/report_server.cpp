#include "axisbench/live/report_server.hpp"

#include <charconv>
#include <fstream>
#include <regex>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "axisbench/platform/files.hpp"

namespace axisbench::bench {
namespace {

constexpr std::uintmax_t kMaxFileBytes = 256u << 20;  // read whole into memory to be sent

std::string escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// A file name served: letters, digits, '.', '_', '-', not starting with '.' (so no "..", no
// hidden file, no path).
bool plain_name(std::string_view name) {
  if (name.empty() || name.size() > 255 || name.front() == '.') return false;
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

// An inline link or image target as written in the page ("" when it is not to be linked).
std::string link_target(const std::string& target, std::string_view file_prefix) {
  if (plain_name(target)) return std::string(file_prefix) + target;
  if (target.rfind("http://", 0) == 0 || target.rfind("https://", 0) == 0 ||
      target.rfind("#", 0) == 0)
    return target;
  return {};
}

// One line's inline markup, on text already escaped (the markup characters are not escaped).
std::string inline_html(std::string_view raw, std::string_view file_prefix) {
  std::string text = escape(raw);
  static const std::regex kImage(R"(!\[([^\]]*)\]\(([^)\s]+)\))");
  static const std::regex kLink(R"(\[([^\]]+)\]\(([^)\s]+)\))");
  static const std::regex kCode("`([^`]+)`");
  static const std::regex kBold(R"(\*\*([^*]+)\*\*)");
  auto replace = [&](const std::regex& re, auto&& make) {
    std::string out;
    auto begin = std::sregex_iterator(text.begin(), text.end(), re);
    std::size_t last = 0;
    for (auto it = begin; it != std::sregex_iterator(); ++it) {
      out.append(text, last, static_cast<std::size_t>(it->position()) - last);
      out += make(*it);
      last = static_cast<std::size_t>(it->position() + it->length());
    }
    out.append(text, last);
    text = std::move(out);
  };
  replace(kImage, [&](const std::smatch& m) {
    const auto target = link_target(m[2].str(), file_prefix);
    return target.empty() ? m[0].str()
                          : fmt::format("<img src=\"{}\" alt=\"{}\">", target, m[1].str());
  });
  replace(kLink, [&](const std::smatch& m) {
    const auto target = link_target(m[2].str(), file_prefix);
    return target.empty() ? m[0].str() : fmt::format("<a href=\"{}\">{}</a>", target, m[1].str());
  });
  replace(kCode, [](const std::smatch& m) { return "<code>" + m[1].str() + "</code>"; });
  replace(kBold, [](const std::smatch& m) { return "<b>" + m[1].str() + "</b>"; });
  return text;
}

std::vector<std::string_view> table_cells(std::string_view line) {
  std::vector<std::string_view> cells;
  if (!line.empty() && line.front() == '|') line.remove_prefix(1);
  if (!line.empty() && line.back() == '|') line.remove_suffix(1);
  while (true) {
    const auto bar = line.find('|');
    auto cell = line.substr(0, bar);
    while (!cell.empty() && cell.front() == ' ') cell.remove_prefix(1);
    while (!cell.empty() && cell.back() == ' ') cell.remove_suffix(1);
    cells.push_back(cell);
    if (bar == std::string_view::npos) break;
    line.remove_prefix(bar + 1);
  }
  return cells;
}

bool separator_row(std::string_view line) {
  return line.find_first_not_of("|-: ") == std::string_view::npos &&
         line.find('-') != std::string_view::npos;
}

constexpr const char* kStyle =
    "<style>body{font:14px system-ui,sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;"
    "background:#fafafa;color:#222}table{border-collapse:collapse;margin:.5em 0}"
    "td,th{border:1px solid #ccc;padding:2px 8px}th{background:#eee}img{max-width:100%;"
    "display:block;margin:.5em 0}pre{background:#eee;padding:.5em;overflow:auto}"
    "nav a{margin-right:1em}</style>";

std::string page(const std::string& title, const std::string& body) {
  return fmt::format(
      "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title>{}"
      "</head><body>{}</body></html>\n",
      escape(title), kStyle, body);
}

nlohmann::json read_session_json(const std::filesystem::path& dir) {
  std::ifstream in(dir / "session.json");
  if (!in) return nullptr;
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception&) {
    return nullptr;
  }
}

std::string field(const nlohmann::json& j, const char* key) {
  if (!j.is_object() || !j.contains(key)) return "?";
  const auto& v = j[key];
  return v.is_string() ? v.get<std::string>() : v.dump();
}

std::string controller_name(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("controller") || !j["controller"].is_object()) return "?";
  return j["controller"].value("name", "?");
}

std::string file_links(std::size_t n, const std::filesystem::path& dir) {
  std::string out = "<nav>";
  out += fmt::format("<a href=\"/s/{}/\">report</a>", n);
  for (const char* name : {"session.json", "report.json", "session.csv"}) {
    if (std::filesystem::is_regular_file(dir / name))
      out += fmt::format("<a href=\"/s/{}/{}\">{}</a>", n, name, name);
  }
  return out + "</nav>";
}

std::string index_page(const std::vector<std::filesystem::path>& dirs) {
  std::string body =
      "<h1>axisbench sessions</h1><p>Finished sessions, read-only.</p><table>"
      "<tr><th>#</th><th>folder</th><th>kind</th><th>controller</th>"
      "<th>started</th><th>end state</th><th>files</th></tr>";
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    const auto j = read_session_json(dirs[i]);
    body += fmt::format(
        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>", i,
        escape(dirs[i].filename().string()), escape(field(j, "kind")), escape(controller_name(j)),
        escape(field(j, "started_at")), escape(field(j, "end_state")), file_links(i, dirs[i]));
  }
  return page("axisbench sessions", body + "</table>");
}

ReportAnswer not_found() { return {404, "text/plain; charset=utf-8", "not found\n", {}}; }

const char* content_type_of(const std::string& ext) {
  if (ext == ".png") return "image/png";
  if (ext == ".json") return "application/json";
  if (ext == ".csv") return "text/csv; charset=utf-8";
  if (ext == ".md") return "text/markdown; charset=utf-8";
  if (ext == ".toml" || ext == ".txt" || ext == ".log") return "text/plain; charset=utf-8";
  return nullptr;
}

using Lines = std::vector<std::string_view>;

Lines split_lines(std::string_view markdown) {
  Lines lines;
  for (std::size_t start = 0; start <= markdown.size();) {
    auto end = markdown.find('\n', start);
    if (end == std::string_view::npos) end = markdown.size();
    auto line = markdown.substr(start, end - start);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    start = end + 1;
  }
  return lines;
}

// The blocks of markdown_html(): each renders the block that starts at line `i` into `out`
// and returns the line after it.

std::size_t fenced_code(const Lines& lines, std::size_t i, std::string& out) {
  out += "<pre>";
  for (++i; i < lines.size() && lines[i].rfind("```", 0) != 0; ++i) out += escape(lines[i]) + "\n";
  out += "</pre>\n";
  return i + 1;
}

std::size_t indented_code(const Lines& lines, std::size_t i, std::string& out) {
  out += "<pre>";
  for (; i < lines.size() && lines[i].rfind("    ", 0) == 0; ++i)
    out += escape(lines[i].substr(4)) + "\n";
  out += "</pre>\n";
  return i;
}

// A pipe table: header, separator, rows.
std::size_t pipe_table(const Lines& lines, std::size_t i, std::string_view file_prefix,
                       std::string& out) {
  out += "<table>\n";
  bool header = true;
  for (; i < lines.size() && !lines[i].empty() && lines[i].front() == '|'; ++i) {
    if (separator_row(lines[i])) continue;
    const bool head = header && i + 1 < lines.size() && separator_row(lines[i + 1]);
    out += "<tr>";
    for (const auto cell : table_cells(lines[i]))
      out += (head ? "<th>" : "<td>") + inline_html(cell, file_prefix) + (head ? "</th>" : "</td>");
    out += "</tr>\n";
    header = false;
  }
  out += "</table>\n";
  return i;
}

bool bullet(std::string_view line) { return line.rfind("- ", 0) == 0 || line.rfind("* ", 0) == 0; }

std::size_t bullet_list(const Lines& lines, std::size_t i, std::string_view file_prefix,
                        std::string& out) {
  out += "<ul>\n";
  for (; i < lines.size() && bullet(lines[i]); ++i)
    out += "<li>" + inline_html(lines[i].substr(2), file_prefix) + "</li>\n";
  out += "</ul>\n";
  return i;
}

// The level of a "# heading" line (1 to 6); 0 when it is none.
std::size_t heading_level(std::string_view line) {
  if (line.empty() || line.front() != '#') return 0;
  const auto level = line.find_first_not_of('#');
  return level != std::string_view::npos && level <= 6 && line[level] == ' ' ? level : 0;
}

}  // namespace

std::string markdown_html(std::string_view markdown, std::string_view file_prefix) {
  std::string out;
  const Lines lines = split_lines(markdown);
  std::string paragraph;
  auto flush_paragraph = [&] {
    if (!paragraph.empty()) out += "<p>" + paragraph + "</p>\n";
    paragraph.clear();
  };
  for (std::size_t i = 0; i < lines.size();) {
    const auto line = lines[i];
    if (line.rfind("```", 0) == 0) {
      flush_paragraph();
      i = fenced_code(lines, i, out);
    } else if (line.rfind("    ", 0) == 0 && paragraph.empty()) {
      i = indented_code(lines, i, out);
    } else if (line.empty()) {
      flush_paragraph();
      ++i;
    } else if (const auto level = heading_level(line); level > 0) {
      flush_paragraph();
      out += fmt::format("<h{0}>{1}</h{0}>\n", level,
                         inline_html(line.substr(level + 1), file_prefix));
      ++i;
    } else if (line.front() == '|') {
      flush_paragraph();
      i = pipe_table(lines, i, file_prefix, out);
    } else if (bullet(line)) {
      flush_paragraph();
      i = bullet_list(lines, i, file_prefix, out);
    } else {
      if (!paragraph.empty()) paragraph += '\n';
      paragraph += inline_html(line, file_prefix);
      ++i;
    }
  }
  flush_paragraph();
  return out;
}

ReportAnswer report_answer(const std::vector<std::filesystem::path>& dirs, std::string_view path) {
  if (path == "/") return {200, "text/html; charset=utf-8", index_page(dirs), {}};
  if (path.rfind("/s/", 0) != 0) return not_found();
  std::string_view rest = path.substr(3);
  const auto slash = rest.find('/');
  const std::string_view number = rest.substr(0, slash);
  std::size_t n = 0;
  const auto [end, ec] = std::from_chars(number.data(), number.data() + number.size(), n);
  if (number.empty() || ec != std::errc() || end != number.data() + number.size() ||
      n >= dirs.size())
    return not_found();
  const auto& dir = dirs[n];
  const std::string_view name = slash == std::string_view::npos ? "" : rest.substr(slash + 1);
  const std::string prefix = fmt::format("/s/{}/", n);
  if (name.empty()) {
    std::string body = "<nav><a href=\"/\">all sessions</a></nav>" + file_links(n, dir);
    if (const auto md = read_whole_file(dir / "report.md")) {
      body += markdown_html(*md, prefix);
    } else {
      body += fmt::format(
          "<h1>{}</h1><p>No report.md in this folder yet (<code>axisbench report {}</code> "
          "writes it).</p>",
          escape(dir.filename().string()), escape(dir.string()));
    }
    return {200, "text/html; charset=utf-8", page(dir.filename().string(), body), {}};
  }
  if (!plain_name(name)) return not_found();
  const auto file = dir / std::string(name);
  std::error_code error;
  const auto status = std::filesystem::symlink_status(file, error);
  if (error || !std::filesystem::is_regular_file(status)) return not_found();
  const char* type = content_type_of(file.extension().string());
  if (type == nullptr) return not_found();
  const auto size = std::filesystem::file_size(file, error);
  if (error) return not_found();
  if (size > kMaxFileBytes)
    return {413,
            "text/plain; charset=utf-8",
            fmt::format("{} is {} bytes, more than the {} this view serves: copy it from {}\n",
                        std::string(name), size, kMaxFileBytes, dir.string()),
            {}};
  auto body = read_whole_file(file);
  if (!body) return not_found();
  ReportAnswer a{200, type, std::move(*body), {}};
  if (file.extension() == ".csv") {
    // The folder's name in the saved file's, reduced to plain characters (it goes in a header).
    std::string folder = dir.filename().string();
    for (char& c : folder)
      if (!plain_name(std::string_view(&c, 1)) && c != '.') c = '_';
    a.download_name = folder + "-" + file.filename().string();
  }
  return a;
}

LiveOptions ReportServer::options_for(const LiveEndpoint& endpoint,
                                      std::vector<std::filesystem::path> dirs) {
  if (dirs.empty()) throw std::invalid_argument("report --serve: give at least one session folder");
  for (const auto& d : dirs) {
    if (!std::filesystem::is_regular_file(d / "session.json"))
      throw std::invalid_argument(fmt::format(
          "report --serve: '{}' is not a session folder (it has no session.json)", d.string()));
  }
  LiveOptions o;
  o.endpoint = endpoint;
  o.report_dirs = std::move(dirs);
  return o;
}

ReportServer::ReportServer(const LiveEndpoint& endpoint, std::vector<std::filesystem::path> dirs)
    : server_(options_for(endpoint, std::move(dirs)), no_stops_) {}

}  // namespace axisbench::bench
