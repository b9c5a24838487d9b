#pragma once
// The recorder: the control loop hands it rows, CAN frames and events through lock-free queues
// (Boost.Lockfree, fixed capacity: pushing never allocates or blocks); its own thread writes
// session.csv, can.log (candump -L) and session.log (spdlog), flushes at least every
// `flush_interval_s`, prints the live status line, and keeps the figures session.json needs
// (metrics, lateness distribution). A full queue drops and counts; a write error is flagged so
// the loop can abort safely.

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/histogram.hpp>
#include <fmt/format.h>
#include <nlohmann/json_fwd.hpp>

#include "axisbench/platform/threads.hpp"
#include "axisbench/record/metrics.hpp"
#include "axisbench/record/session_row.hpp"
#include "axisbench/rigbus/bench_node.hpp"

namespace spdlog {
class logger;
}

namespace axisbench::bench {

class AppendReserve;  // session_files.hpp

enum class EventLevel : std::uint8_t { kInfo, kWarning, kError };

struct RecorderOptions {
  std::filesystem::path dir;
  int motor_count = 2;
  bool with_truth = false;
  std::string can_interface = "inproc";
  /// Added to frame timestamps (loop clock, us) to write candump's epoch times.
  std::int64_t frame_time_offset_us = 0;
  bool status_line = true;
  double status_hz = 4.0;
  double flush_interval_s = 0.5;
  /// The virtual clock has no deadline: a full queue makes the loop wait for the writer instead
  /// of dropping (a simulation loses nothing however fast it runs). Never on the real clock.
  bool wait_when_full = false;
  std::size_t row_capacity = 1 << 14;
  std::size_t frame_capacity = 1 << 16;
};

struct RecorderCounters {
  std::uint64_t rows_written = 0;        ///< reached session.csv whole (written without error)
  std::uint64_t rows_not_written = 0;    ///< queued, but a write error kept them off the disk
  std::uint64_t rows_dropped = 0;        ///< queue full
  std::uint64_t frames_written = 0;      ///< in can.log, counted at each successful flush
  std::uint64_t frames_not_written = 0;  ///< written after the last good flush, then a flush failed
  std::uint64_t frames_dropped = 0;      ///< queue full
  std::uint64_t events_dropped = 0;
  std::uint64_t flushes = 0;
};

/// A distribution of microsecond figures (loop lateness, compute time) in fixed memory: 1 us
/// bins up to 100 ms (above: counted, and the exact maximum kept), so a session of any length
/// costs the same ~400 kB. Percentiles are exact to the bin (1 us) below 100 ms.
class MicrosecondDistribution {
 public:
  MicrosecondDistribution();
  void add(double us);
  /// {"count"} when empty; else {"count", "mean", "p50", "p99", "max"}.
  nlohmann::json to_json() const;

 private:
  double percentile(double q) const;
  static constexpr int kRangeUs = 100000;  ///< 1 us bins over [0, 100 ms)
  using Axis = boost::histogram::axis::integer<int>;
  using Histogram = decltype(boost::histogram::make_histogram_with(std::vector<std::uint32_t>(),
                                                                   Axis(0, kRangeUs)));
  Histogram histogram_;
  std::uint64_t count_ = 0;
  double sum_ = 0.0, max_ = 0.0;
};

/// The live status line as printed: at most 100 columns, units named.
std::string status_line_text(const SessionRow& row);

/// The operator's console, written by the recorder thread only. On a terminal the status line is
/// redrawn in place and events go on lines of their own; to a pipe or file every status is a line.
/// A stream that fails (a closed pipe, a hung-up terminal) is never written again: printing is
/// the one thing a lost console stops, the session and its files carry on.
class Console {
 public:
  Console(std::FILE* status, std::FILE* events);
  void status(const std::string& line);
  void event(const char* prefix, const char* text);
  /// Ends a line redrawn in place.
  void close();
  bool redraws() const { return status_is_tty_; }
  bool status_ok() const { return status_ok_; }
  bool events_ok() const { return events_ok_; }

 private:
  static bool put(std::FILE* stream, bool& ok, const char* a, const char* b, const char* end);
  std::FILE* status_;
  std::FILE* events_;
  bool status_is_tty_;
  bool same_terminal_;
  bool status_ok_ = true, events_ok_ = true;
  bool status_pending_ = false;  ///< a status line without its newline is on the terminal
};

class Recorder final : public rigbus::FrameTap {
 public:
  /// Opens every file (throws std::runtime_error naming the file when it cannot) and starts
  /// the writer thread.
  explicit Recorder(const RecorderOptions& options);
  ~Recorder() override;
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  /// Loop side: never blocks, never allocates. False (and counted) when the queue is full.
  bool push_row(const SessionRow& row);
  void on_frame(const can::CanFrame& frame, bool transmitted) override;

  /// Loop side: formats into a fixed buffer (truncating), no allocation.
  template <typename... Args>
  void event(std::uint64_t t_us, EventLevel level, fmt::format_string<Args...> format,
             Args&&... args) {
    EventRecord e;
    e.t_us = t_us;
    e.level = level;
    const auto result =
        fmt::format_to_n(e.text.data(), e.text.size() - 1, format, std::forward<Args>(args)...);
    *result.out = '\0';
    push_event(e);
  }

  /// Drains the queues, flushes and closes the files, joins the thread. Idempotent.
  void stop();

  /// True once a write or flush failed (disk full, ...): the loop must stop the motors.
  bool write_failed() const { return write_failed_.load(std::memory_order_relaxed); }

  /// Loop side, virtual clock only (it blocks): returns once everything pushed before the call
  /// is written and flushed, so write_failed() is up to date. On the real clock the writer
  /// flushes every `flush_interval_s` of real time; a virtual session, many times faster, calls
  /// this every `flush_interval_s` of session time to get the same detection.
  void sync();
  double flush_interval_s() const { return options_.flush_interval_s; }

  // Valid after stop():
  const RecorderCounters& counters() const { return counters_; }
  const SessionMetrics& metrics() const { return metrics_; }
  /// Lateness distribution over every row: {"p50":..,"p99":..,"max":..,"mean":..} in us,
  /// and the same for the compute time.
  nlohmann::json timing_json() const;
  std::shared_ptr<spdlog::logger> logger() const { return logger_; }
  /// Frames dropped at the queue plus rows dropped: what a reader would miss.
  std::uint64_t frames_dropped() const { return frames_dropped_.load(); }
  std::uint64_t rows_dropped() const { return rows_dropped_.load(); }

 private:
  struct EventRecord {
    std::uint64_t t_us = 0;
    EventLevel level = EventLevel::kInfo;
    std::array<char, 512> text{};  // a refusal naming two boards in full fits
  };
  struct TappedFrame {
    can::CanFrame frame;
    bool transmitted = false;
  };
  struct Queues;

  void push_event(const EventRecord& e);
  void run();
  bool drain();
  void flush_files();

  RecorderOptions options_;
  Console console_{stdout, stderr};
  std::unique_ptr<Queues> queues_;
  std::shared_ptr<spdlog::logger> logger_;
  std::unique_ptr<AppendReserve> log_reserve_;  ///< session.log's room on a full disk
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> write_failed_{false};
  std::atomic<std::uint64_t> rows_dropped_{0}, frames_dropped_{0}, events_dropped_{0};
  std::atomic<std::uint64_t> sync_requested_{0}, sync_done_{0};
  std::mutex sync_mutex_;
  std::condition_variable sync_cv_;
  bool writer_done_ = false;  ///< under sync_mutex_
  HelperThread thread_;       // SCHED_OTHER, off the loop's CPU (threads.hpp)
  bool stopped_ = false;
  // Writer-thread state:
  struct Files;
  std::unique_ptr<Files> files_;
  RecorderCounters counters_;
  SessionMetrics metrics_;
  MicrosecondDistribution lateness_us_, compute_us_;
  SessionRow last_row_{};
  bool have_row_ = false;
  bool console_loss_logged_ = false;
  std::uint64_t frames_unflushed_ = 0;
};

}  // namespace axisbench::bench
