#include "axisbench/platform/threads.hpp"

#include <fcntl.h>
#include <sched.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <future>
#include <memory>
#include <mutex>
#include <system_error>

#include <dirent.h>
#include <nlohmann/json.hpp>

namespace axisbench::bench {
namespace {

// The helpers, so that reserving the loop's CPU can move those already running. Taken at a
// helper's start and end and by reserve_loop_cpu(): never by the loop while it steps.
struct Registry {
  std::mutex mutex;
  cpu_set_t process{};  // the CPUs the process could use at the first call
  int loop_cpu = -1;
  std::vector<pid_t> helpers;

  Registry() {
    CPU_ZERO(&process);
    if (sched_getaffinity(0, sizeof process, &process) != 0 || CPU_COUNT(&process) == 0) {
      for (long c = 0; c < sysconf(_SC_NPROCESSORS_CONF) && c < CPU_SETSIZE; ++c)
        CPU_SET(static_cast<unsigned>(c), &process);
    }
  }
  // Called with `mutex` held.
  cpu_set_t helper_set() const {
    cpu_set_t s = process;
    if (loop_cpu >= 0 && CPU_COUNT(&s) > 1) CPU_CLR(static_cast<unsigned>(loop_cpu), &s);
    if (CPU_COUNT(&s) == 0) s = process;
    return s;
  }
};

Registry& registry() {
  static Registry r;
  return r;
}

// At start-up, before any thread can pin itself: the process's CPUs as it was started.
[[maybe_unused]] const bool kPrimed = (registry(), true);

std::vector<int> to_list(const cpu_set_t& s) {
  std::vector<int> cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c)
    if (CPU_ISSET(static_cast<unsigned>(c), &s)) cpus.push_back(c);
  return cpus;
}

struct Start {
  std::function<void()> body;
  std::promise<void> registered;  // the creator waits for it: see HelperThread's constructor
};

void* trampoline(void* arg) {
  std::unique_ptr<Start> start(static_cast<Start*>(arg));
  const pid_t tid = current_tid();
  auto& r = registry();
  {
    // The attributes set the affinity at creation; this covers a reservation made between
    // pthread_create and now.
    std::lock_guard lock(r.mutex);
    r.helpers.push_back(tid);
    const cpu_set_t s = r.helper_set();
    sched_setaffinity(0, sizeof s, &s);
  }
  start->registered.set_value();
  try {
    start->body();
  } catch (...) {
    std::terminate();  // as std::thread does
  }
  std::lock_guard lock(r.mutex);
  r.helpers.erase(std::remove(r.helpers.begin(), r.helpers.end(), tid), r.helpers.end());
  return nullptr;
}

std::string policy_name(int policy) {
  switch (policy) {
    case SCHED_OTHER:
      return "SCHED_OTHER";
    case SCHED_FIFO:
      return "SCHED_FIFO";
    case SCHED_RR:
      return "SCHED_RR";
    case SCHED_BATCH:
      return "SCHED_BATCH";
    case SCHED_IDLE:
      return "SCHED_IDLE";
#ifdef SCHED_DEADLINE
    case SCHED_DEADLINE:
      return "SCHED_DEADLINE";
#endif
    default:
      return "?";
  }
}

}  // namespace

pid_t current_tid() { return static_cast<pid_t>(syscall(SYS_gettid)); }

HelperThread::HelperThread(const std::string& name, std::function<void()> body) {
  auto& r = registry();
  cpu_set_t cpus;
  {
    std::lock_guard lock(r.mutex);
    cpus = r.helper_set();
  }
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  sched_param param{};
  param.sched_priority = 0;
  pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
  pthread_attr_setschedpolicy(&attr, SCHED_OTHER);
  pthread_attr_setschedparam(&attr, &param);
  pthread_attr_setaffinity_np(&attr, sizeof cpus, &cpus);
  auto start = std::make_unique<Start>();
  start->body = std::move(body);
  std::future<void> registered = start->registered.get_future();
  const int rc = pthread_create(&handle_, &attr, trampoline, start.get());
  pthread_attr_destroy(&attr);
  if (rc != 0) throw std::system_error(rc, std::generic_category(), "thread " + name);
  static_cast<void>(start.release());  // the thread owns it now
  joinable_ = true;
  // Named from here, so that it has its name as soon as the constructor returns.
  pthread_setname_np(handle_, name.substr(0, 15).c_str());
  // Once registered, a later reserve_loop_cpu() moves it too: whatever the order of start-up.
  registered.wait();
}

HelperThread::HelperThread(HelperThread&& other) noexcept
    : handle_(other.handle_), joinable_(other.joinable_) {
  other.joinable_ = false;
}

HelperThread& HelperThread::operator=(HelperThread&& other) noexcept {
  if (this != &other) {
    join();
    handle_ = other.handle_;
    joinable_ = other.joinable_;
    other.joinable_ = false;
  }
  return *this;
}

HelperThread::~HelperThread() { join(); }

void HelperThread::join() {
  if (!joinable_) return;
  pthread_join(handle_, nullptr);
  joinable_ = false;
}

std::vector<int> reserve_loop_cpu(int cpu) {
  auto& r = registry();
  std::lock_guard lock(r.mutex);
  r.loop_cpu = cpu;
  const cpu_set_t s = r.helper_set();
  for (pid_t tid : r.helpers) sched_setaffinity(tid, sizeof s, &s);
  return to_list(s);
}

std::vector<int> helper_cpus() {
  auto& r = registry();
  std::lock_guard lock(r.mutex);
  return to_list(r.helper_set());
}

std::vector<int> process_cpus() {
  auto& r = registry();
  std::lock_guard lock(r.mutex);
  return to_list(r.process);
}

std::optional<std::vector<int>> parse_cpu_list(std::string_view text) {
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.remove_suffix(1);
  std::vector<int> cpus;
  if (text.empty()) return cpus;
  auto number = [&text](int& out) {
    std::size_t n = 0;
    out = 0;
    while (n < text.size() && text[n] >= '0' && text[n] <= '9' && n < 5) {
      out = out * 10 + (text[n] - '0');
      ++n;
    }
    text.remove_prefix(n);
    return n > 0 && out < CPU_SETSIZE;
  };
  for (;;) {
    int first = 0;
    if (!number(first)) return std::nullopt;
    int last = first;
    if (!text.empty() && text.front() == '-') {
      text.remove_prefix(1);
      if (!number(last) || last < first) return std::nullopt;
    }
    for (int c = first; c <= last; ++c) cpus.push_back(c);
    if (text.empty()) break;
    if (text.front() != ',') return std::nullopt;
    text.remove_prefix(1);
  }
  std::sort(cpus.begin(), cpus.end());
  cpus.erase(std::unique(cpus.begin(), cpus.end()), cpus.end());
  return cpus;
}

namespace {
// A CPU list file of sysfs; nullopt when unreadable or not a list.
std::optional<std::vector<int>> read_cpu_list(const char* path) {
  std::ifstream in(path);
  std::string line;
  if (!std::getline(in, line)) return std::nullopt;
  return parse_cpu_list(line);
}
}  // namespace

std::vector<int> isolated_cpus() {
  return read_cpu_list("/sys/devices/system/cpu/isolated").value_or(std::vector<int>{});
}

std::vector<int> online_cpus() {
  if (auto cpus = read_cpu_list("/sys/devices/system/cpu/online"); cpus && !cpus->empty())
    return *cpus;
  std::vector<int> cpus;
  for (long c = 0; c < std::max(1L, sysconf(_SC_NPROCESSORS_ONLN)) && c < CPU_SETSIZE; ++c)
    cpus.push_back(static_cast<int>(c));
  return cpus;
}

bool pin_current_thread(int cpu) {
  if (cpu < 0 || cpu >= CPU_SETSIZE) {
    errno = EINVAL;
    return false;
  }
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(static_cast<unsigned>(cpu), &one);
  return sched_setaffinity(0, sizeof one, &one) == 0;
}

std::vector<int> loop_cpu_candidates() {
  std::vector<int> order;
  for (const auto& set : {isolated_cpus(), process_cpus()}) {
    for (auto c = set.rbegin(); c != set.rend(); ++c) {
      if (std::find(order.begin(), order.end(), *c) == order.end()) order.push_back(*c);
    }
  }
  return order;
}

std::vector<ThreadInfo> list_threads(pid_t loop_tid) {
  std::vector<ThreadInfo> out;
  DIR* dir = opendir("/proc/self/task");
  if (dir == nullptr) return out;
  while (const dirent* e = readdir(dir)) {
    if (e->d_name[0] < '0' || e->d_name[0] > '9') continue;
    ThreadInfo t;
    t.tid = static_cast<pid_t>(std::strtol(e->d_name, nullptr, 10));
    std::ifstream comm(std::string("/proc/self/task/") + e->d_name + "/comm");
    std::getline(comm, t.name);
    const int policy = sched_getscheduler(t.tid);
    t.policy = policy < 0 ? "?" : policy_name(policy & ~SCHED_RESET_ON_FORK);
    sched_param param{};
    if (sched_getparam(t.tid, &param) == 0) t.priority = param.sched_priority;
    cpu_set_t s;
    CPU_ZERO(&s);
    if (sched_getaffinity(t.tid, sizeof s, &s) == 0) t.cpus = to_list(s);
    t.loop = t.tid == loop_tid;
    out.push_back(std::move(t));
  }
  closedir(dir);
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.tid < b.tid; });
  return out;
}

std::string hold_cpu_wakeup_latency(int max_us) {
  // Held for the process's lifetime on purpose: the kernel drops the request when the file is
  // closed, and the loop's memory lock and scheduling (request_realtime) last as long.
  static int fd = -1;
  static std::mutex mutex;
  std::lock_guard lock(mutex);
  if (fd < 0) fd = ::open("/dev/cpu_dma_latency", O_RDWR | O_CLOEXEC);
  if (fd < 0) {
    return "--rt: CPU wake-up latency not held (/dev/cpu_dma_latency: " +
           std::string(std::strerror(errno)) + "): idle CPUs may take their deepest C-state";
  }
  const std::int32_t value = max_us;
  if (::write(fd, &value, sizeof value) != static_cast<ssize_t>(sizeof value)) {
    return "--rt: CPU wake-up latency not held (writing /dev/cpu_dma_latency: " +
           std::string(std::strerror(errno)) + ")";
  }
  return "--rt: CPU wake-up latency held at " + std::to_string(max_us) +
         " us (/dev/cpu_dma_latency, as cyclictest)";
}

nlohmann::json threads_json(pid_t loop_tid) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& t : list_threads(loop_tid)) {
    list.push_back({{"tid", t.tid},
                    {"name", t.name},
                    {"loop", t.loop},
                    {"policy", t.policy},
                    {"priority", t.priority},
                    {"cpus", t.cpus}});
  }
  return list;
}

}  // namespace axisbench::bench
