// Every config error names its key: for every key of config_key_names(), a value of
// the wrong type and values out of the range that config_reference() advertises are refused by
// apply_override with a ConfigError whose key() is that key and whose message names it; unknown
// keys likewise; and every inconsistent pair of validate() names the key(s) it is about.

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "axisbench/config/config.hpp"

namespace axisbench::bench {
namespace {

struct KeySpec {
  std::string key;
  std::string kind;  // number, integer, enum, string, boolean, numbers, integers
  double lo = NAN, hi = NAN;
  bool open = false;  // (lo, hi) rather than [lo, hi]
  std::size_t min_len = 0, max_len = 0;
};

// Reads the allowed values of every key back from config_reference(), so that a new key or a
// changed range is covered without editing this test. (Plain string parsing: <regex> trips
// GCC 12's -Wmaybe-uninitialized in the ASan build.)
std::map<std::string, KeySpec> reference() {
  std::map<std::string, KeySpec> out;
  std::istringstream in(config_reference());
  std::string line;
  auto after = [](const std::string& text, const std::string& marker, std::string& rest) {
    const auto at = text.find(marker);
    if (at == std::string::npos) return false;
    rest = text.substr(at + marker.size());
    return true;
  };
  // "[lo, hi]" or "(lo, hi)" at the start of `text`.
  auto range = [](const std::string& text, KeySpec& spec) {
    if (text.empty() || (text[0] != '[' && text[0] != '(')) return;
    spec.open = text[0] == '(';
    const auto comma = text.find(',');
    const auto close = text.find_first_of("])");
    spec.lo = std::stod(text.substr(1, comma - 1));
    spec.hi = std::stod(text.substr(comma + 1, close - comma - 1));
  };
  while (std::getline(in, line)) {
    if (line.rfind("      ", 0) == 0) continue;  // a key's help text, under its line
    std::istringstream words(line);
    KeySpec s;
    if (!(words >> s.key)) continue;
    std::string rest;
    const std::string desc = line.substr(line.find(s.key) + s.key.size());
    if (after(desc, "a number in ", rest)) {
      s.kind = "number";
      range(rest, s);
    } else if (after(desc, "an integer in ", rest)) {
      s.kind = "integer";
      range(rest, s);
    } else if (after(desc, "an array of ", rest)) {
      std::istringstream a(rest);
      std::string word;
      a >> s.min_len >> word;
      s.max_len = s.min_len;
      if (word == "to") a >> s.max_len >> word;
      s.kind = word;  // numbers | integers
      a >> word;      // in
      std::string tail;
      std::getline(a, tail);
      range(tail.substr(tail.find_first_of("[(")), s);
    } else if (desc.find("one of: ") != std::string::npos) {
      s.kind = "enum";
    } else if (desc.find("a string") != std::string::npos) {
      s.kind = "string";
    } else if (desc.find("true or false") != std::string::npos) {
      s.kind = "boolean";
    } else {
      continue;
    }
    out[s.key] = s;
  }
  return out;
}

// The override must be refused with a ConfigError naming `key`.
void expect_refused(const std::string& assignment, const std::string& key) {
  SCOPED_TRACE(assignment);
  Config c;
  try {
    apply_override(c, assignment);
    validate(c);
    ADD_FAILURE() << "accepted: " << assignment;
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.key(), key) << e.what();
    EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a ConfigError: " << e.what();
  }
}

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  std::string t = s.str();
  if (t.find_first_of(".eEn") == std::string::npos) t += ".0";  // a TOML float
  return t;
}

std::string array_of(std::size_t n, const std::string& v) {
  std::string out = "[";
  for (std::size_t i = 0; i < n; ++i) out += (i ? ", " : "") + v;
  return out + "]";
}

TEST(ConfigErrors, TheReferenceDescribesEveryKey) {
  const auto ref = reference();
  for (const auto& key : config_key_names()) EXPECT_EQ(ref.count(key), 1u) << key;
  EXPECT_EQ(ref.size(), config_key_names().size());
}

TEST(ConfigErrors, EveryKeyRefusesAWrongTypeNamingTheKey) {
  const auto ref = reference();
  for (const auto& key : config_key_names()) {
    const auto& s = ref.at(key);
    if (s.kind == "number" || s.kind == "integer") {
      expect_refused(key + "=\"text\"", key);
      expect_refused(key + "=[1, 2]", key);
      expect_refused(key + "=true", key);
      if (s.kind == "integer") expect_refused(key + "=" + num(std::floor(s.lo) + 0.5), key);
    } else if (s.kind == "numbers" || s.kind == "integers") {
      expect_refused(key + "=3", key);
      expect_refused(key + "=" + array_of(s.min_len, "\"a\""), key);
      if (s.kind == "integers")
        expect_refused(key + "=" + array_of(s.min_len, num(s.lo + 0.5)), key);
    } else {  // enum, string, boolean
      expect_refused(key + "=3", key);
      expect_refused(key + "=[\"a\"]", key);
      if (s.kind == "enum") expect_refused(key + "=no-such-choice", key);
      if (s.kind == "boolean") {
        expect_refused(key + "=\"true\"", key);
        expect_refused(key + "=yes", key);
      }
    }
  }
}

TEST(ConfigErrors, EveryRangedKeyRefusesValuesOutOfRangeNamingTheKey) {
  const auto ref = reference();
  std::size_t checked = 0;
  for (const auto& key : config_key_names()) {
    const auto& s = ref.at(key);
    if (std::isnan(s.lo)) continue;
    const bool integer = s.kind == "integer" || s.kind == "integers";
    const double span = std::max(s.hi - s.lo, 1.0);
    // Just outside each end (for integers the next integer; for (lo, hi) the end itself), and far.
    std::vector<double> bad;
    if (integer) {
      bad = {s.lo - 1, s.hi + 1, s.hi + span};
      if (s.hi > 1e15) bad = {s.lo - 1};  // beyond 2^53 a TOML integer still fits: skip the top
    } else if (s.open) {
      bad = {s.lo, s.hi, s.hi + span};
    } else {
      bad = {s.lo - 1e-6 * span, s.hi + 1e-6 * span, s.hi + span, s.lo - span};
    }
    for (double v : bad) {
      const std::string text = integer ? std::to_string(static_cast<long long>(v)) : num(v);
      if (s.kind == "numbers" || s.kind == "integers") {
        expect_refused(key + "=" + array_of(s.min_len, text), key);
      } else {
        expect_refused(key + "=" + text, key);
      }
    }
    if (!integer) {
      expect_refused(key + "=nan", key);
      expect_refused(key + "=inf", key);
    }
    if (s.kind == "numbers" || s.kind == "integers") {
      // Wrong lengths.
      const std::string ok = integer ? std::to_string(static_cast<long long>(s.lo))
                                     : num(s.open ? (s.lo + s.hi) / 2 : s.lo);
      if (s.min_len > 0) expect_refused(key + "=" + array_of(s.min_len - 1, ok), key);
      expect_refused(key + "=" + array_of(s.max_len + 1, ok), key);
    }
    ++checked;
  }
  EXPECT_GT(checked, 60u);
}

TEST(ConfigErrors, UnknownKeysAreNamed) {
  expect_refused("control.no_such_key=1", "control.no_such_key");
  expect_refused("no_such_section.key=1", "no_such_section.key");
  expect_refused("safety.imu_timeout=0.1", "safety.imu_timeout");
  {
    Config c;
    try {
      load_config_text(c, "[control]\nstep_s = 0.01\nstepsize = 0.01\n", "bench.toml");
      ADD_FAILURE() << "unknown key accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key(), "control.stepsize");
      EXPECT_NE(std::string(e.what()).find("control.stepsize"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bench.toml"), std::string::npos) << e.what();
    }
  }
  {
    Config c;
    try {
      load_config_text(c, "[nosection]\nx = 1\n", "bench.toml");
      ADD_FAILURE() << "unknown section accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("nosection"), std::string::npos) << e.what();
    }
  }
  {
    // A wrong type inside a file names the key and the file.
    Config c;
    try {
      load_config_text(c, "[safety]\nimu_silence_timeout_s = \"fast\"\n", "bench.toml");
      ADD_FAILURE() << "wrong type accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key(), "safety.imu_silence_timeout_s");
      EXPECT_NE(std::string(e.what()).find("safety.imu_silence_timeout_s"), std::string::npos)
          << e.what();
    }
  }
}

struct PairCase {
  std::vector<std::string> overrides;
  std::string key;                 ///< ConfigError::key()
  std::vector<std::string> named;  ///< also in the message
};

TEST(ConfigErrors, EveryInconsistentPairNamesItsKeys) {
  const std::vector<PairCase> cases{
      {{"rig.plant_step_s=0.0003"}, "control.step_s", {"control.step_s", "rig.plant_step_s"}},
      {{"imu.rate_hz=300"}, "imu.rate_hz", {"imu.rate_hz", "rig.plant_step_s"}},
      {{"control.actuator_pole=60"},
       "control.actuator_pole",
       {"control.actuator_pole", "control.step_s"}},
      {{"mixer.base_thrust_n=12"},
       "mixer.base_thrust_n",
       {"mixer.base_thrust_n", "esc.max_thrust_n"}},
      {{"control.torque_limit_nm=5"},
       "control.torque_limit_nm",
       {"control.torque_limit_nm", "mixer.base_thrust_n", "esc.max_thrust_n"}},
      {{"safety.imu_silence_timeout_s=0.005"},
       "safety.imu_silence_timeout_s",
       {"safety.imu_silence_timeout_s", "imu.rate_hz"}},
      {{"safety.esc_silence_timeout_s=0.03"},
       "safety.esc_silence_timeout_s",
       {"safety.esc_silence_timeout_s", "can.esc_status_hz"}},
      {{"control.known_torque=pendulum"},
       "control.pendulum_mgl_nm",
       {"control.pendulum_mgl_nm", "control.known_torque"}},
      {{"can.esc_node_ids=[30, 31, 32]", "can.esc_indices=[0, 1, 2]"},
       "can.esc_node_ids",
       {"can.esc_node_ids", "mixer.geometry"}},
      {{"mixer.geometry=x"}, "can.esc_node_ids", {"can.esc_node_ids", "mixer.geometry"}},
      {{"can.esc_indices=[0]"}, "can.esc_indices", {"can.esc_indices", "can.esc_node_ids"}},
      {{"can.imu_node_id=30"}, "can.esc_node_ids", {"can.imu_node_id", "can.esc_node_ids"}},
      {{"can.bench_node_id=20"}, "can.esc_node_ids", {"can.bench_node_id", "can.imu_node_id"}},
      {{"can.esc_node_ids=[20, 31]"},
       "can.esc_node_ids",
       {"can.imu_node_id"}},  // an ESC ID may repeat, not be the IMU's
      {{"can.esc_indices=[1, 1]"}, "can.esc_indices", {"can.esc_indices"}},
      {{"can.id_esc_status=1030"},
       "can.id_raw_command",
       {"can.id_raw_command", "can.id_esc_status"}},
      {{"can.id_node_status=1003"}, "can.id_raw_command", {"can.id_raw_imu", "can.id_node_status"}},
      {{"safety.tilt_limit_rad=0.8"},
       "safety.tilt_limit_rad",
       {"safety.tilt_limit_rad", "rig.stop_angle_rad"}},
      {{"rig.stop_angle_rad=0.2"}, "safety.tilt_limit_rad", {"rig.stop_angle_rad"}},
  };
  for (const auto& c : cases) {
    std::string all;
    for (const auto& o : c.overrides) all += o + " ";
    SCOPED_TRACE(all);
    Config config;
    for (const auto& o : c.overrides) apply_override(config, o);  // each is valid on its own
    try {
      validate(config);
      ADD_FAILURE() << "accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(e.key(), c.key) << e.what();
      for (const auto& k : c.named)
        EXPECT_NE(std::string(e.what()).find(k), std::string::npos) << e.what();
    }
  }
}

// A key renamed to say what it is is still read by its old name, in a file and in
// --set, with one warning naming the new name; the effective config uses the new name only;
// old and new name together are refused naming both.
struct Renamed {
  std::string old_name, new_name;
  std::string section() const { return new_name.substr(0, new_name.find('.')); }
  std::string old_leaf() const { return old_name.substr(old_name.find('.') + 1); }
  std::string new_leaf() const { return new_name.substr(new_name.find('.') + 1); }
  // The key's value in the effective config.
  double value(const Config& c) const {
    return config_to_json(c)[section()][new_leaf()].get<double>();
  }
  // A value in range other than the default.
  double other_value() const {
    const auto range = config_key_range(new_name);
    return range ? (range->lo + range->hi) / 2.0 : NAN;
  }
};

std::vector<Renamed> renamed_keys() {
  std::vector<Renamed> out;
  for (const auto& r : renamed_config_keys()) out.push_back({r.old_name, r.new_name});
  return out;
}

bool has_line_starting(const std::string& text, const std::string& start) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(start, 0) == 0) return true;
  }
  return false;
}

TEST(ConfigErrors, TheRenamedKeysAreTheOnesOfIssue12) {
  std::map<std::string, std::string> names;
  for (const auto& r : renamed_keys()) names[r.old_name] = r.new_name;
  EXPECT_EQ(names["can.esc_timeout_s"], "can.esc_command_timeout_s");
  EXPECT_EQ(names["safety.esc_timeout_s"], "safety.esc_silence_timeout_s");
  EXPECT_EQ(names["safety.imu_timeout_s"], "safety.imu_silence_timeout_s");
  EXPECT_EQ(names["session.status_hz"], "session.status_line_hz");
  const auto keys = config_key_names();
  for (const auto& r : renamed_keys()) {
    EXPECT_NE(std::find(keys.begin(), keys.end(), r.new_name), keys.end()) << r.new_name;
    EXPECT_EQ(std::find(keys.begin(), keys.end(), r.old_name), keys.end()) << r.old_name;
  }
}

TEST(ConfigErrors, AnOldNameInSetStillWorksAndWarnsOnceWithTheNewName) {
  for (const auto& r : renamed_keys()) {
    SCOPED_TRACE(r.old_name);
    const double v = r.other_value();
    ASSERT_TRUE(std::isfinite(v));
    Config c;
    ASSERT_NE(r.value(c), v);
    const std::string assignment = r.old_name + "=" + num(v);
    apply_override(c, assignment);
    apply_override(c, assignment);  // the same words twice: one warning
    EXPECT_DOUBLE_EQ(r.value(c), v);
    ASSERT_EQ(c.warnings.size(), 1u);
    EXPECT_NE(c.warnings[0].find("'" + r.old_name + "'"), std::string::npos) << c.warnings[0];
    EXPECT_NE(c.warnings[0].find("'" + r.new_name + "'"), std::string::npos) << c.warnings[0];
    EXPECT_NE(c.warnings[0].find("--set " + assignment), std::string::npos) << c.warnings[0];
    // The effective config speaks the new name only.
    const std::string toml = config_to_toml(c);
    EXPECT_TRUE(has_line_starting(toml, r.new_leaf() + " = ")) << toml;
    EXPECT_FALSE(has_line_starting(toml, r.old_leaf() + " = ")) << toml;
    EXPECT_FALSE(config_to_json(c)[r.section()].contains(r.old_leaf()));
    // The new name gives no warning.
    Config fresh;
    apply_override(fresh, r.new_name + "=" + num(v));
    EXPECT_TRUE(fresh.warnings.empty());
    EXPECT_DOUBLE_EQ(r.value(fresh), v);
  }
}

TEST(ConfigErrors, AnOldNameInAFileStillWorksAndWarnsWithTheFileAndLine) {
  for (const auto& r : renamed_keys()) {
    SCOPED_TRACE(r.old_name);
    const double v = r.other_value();
    Config c;
    load_config_text(c, "# comment\n[" + r.section() + "]\n" + r.old_leaf() + " = " + num(v) + "\n",
                     "bench.toml");
    EXPECT_DOUBLE_EQ(r.value(c), v);
    ASSERT_EQ(c.warnings.size(), 1u);
    EXPECT_NE(c.warnings[0].find("bench.toml:3"), std::string::npos) << c.warnings[0];
    EXPECT_NE(c.warnings[0].find("'" + r.old_name + "'"), std::string::npos) << c.warnings[0];
    EXPECT_NE(c.warnings[0].find("'" + r.new_name + "'"), std::string::npos) << c.warnings[0];
    // A file may give the old name and --set the new one (an override), and the other way.
    apply_override(c, r.new_name + "=" + num(r.other_value() / 2.0));
    EXPECT_DOUBLE_EQ(r.value(c), v / 2.0);
  }
}

TEST(ConfigErrors, OldAndNewNameTogetherAreRefusedNamingBoth) {
  for (const auto& r : renamed_keys()) {
    SCOPED_TRACE(r.old_name);
    const std::string v = num(r.other_value());
    auto expect_both = [&](const ConfigError& e, const std::string& also) {
      EXPECT_EQ(e.key(), r.new_name) << e.what();
      const std::string what = e.what();
      EXPECT_NE(what.find("'" + r.old_name + "'"), std::string::npos) << what;
      EXPECT_NE(what.find("'" + r.new_name + "'"), std::string::npos) << what;
      EXPECT_NE(what.find(also), std::string::npos) << what;
    };
    {
      Config c;
      try {
        load_config_text(c,
                         "[" + r.section() + "]\n" + r.old_leaf() + " = " + v + "\n" +
                             r.new_leaf() + " = " + v + "\n",
                         "bench.toml");
        ADD_FAILURE() << "both names accepted in a file";
      } catch (const ConfigError& e) {
        expect_both(e, "bench.toml:");
      }
      EXPECT_TRUE(c.warnings.empty());  // a refused file leaves the config untouched
    }
    for (const bool old_first : {true, false}) {
      Config c;
      const std::vector<std::string> both{r.old_name + "=" + v, r.new_name + "=" + v};
      try {
        apply_overrides(c, old_first ? both : std::vector<std::string>{both[1], both[0]});
        ADD_FAILURE() << "both names accepted in --set";
      } catch (const ConfigError& e) {
        expect_both(e, "--set");
      }
    }
  }
}

TEST(ConfigErrors, AnOldNameOutOfRangeNamesTheNewAndTheGivenName) {
  for (const auto& r : renamed_keys()) {
    SCOPED_TRACE(r.old_name);
    const auto range = config_key_range(r.new_name);
    ASSERT_TRUE(range);
    const std::string bad = num(range->hi * 2.0);
    for (const bool in_file : {false, true}) {
      Config c;
      try {
        if (in_file) {
          load_config_text(c, "[" + r.section() + "]\n" + r.old_leaf() + " = " + bad + "\n",
                           "bench.toml");
        } else {
          apply_override(c, r.old_name + "=" + bad);
        }
        ADD_FAILURE() << "out of range accepted";
      } catch (const ConfigError& e) {
        EXPECT_EQ(e.key(), r.new_name) << e.what();
        const std::string what = e.what();
        EXPECT_NE(what.find("old name '" + r.old_name + "'"), std::string::npos) << what;
        if (in_file) {
          EXPECT_NE(what.find("bench.toml:2"), std::string::npos) << what;
        }
      }
    }
  }
}

TEST(ConfigErrors, TheReferenceExplainsARenamedKeyAndItsOldName) {
  const std::string ref = config_reference();
  for (const auto& r : renamed_keys()) {
    const auto at = ref.find("  " + r.new_name + " ");
    ASSERT_NE(at, std::string::npos) << r.new_name;
    const auto help_start = ref.find('\n', at) + 1;
    const std::string help = ref.substr(help_start, ref.find('\n', help_start) - help_start);
    EXPECT_EQ(help.rfind("      ", 0), 0u) << help;
    EXPECT_NE(help.find("Old name: " + r.old_name), std::string::npos) << help;
  }
  // The two timeouts that were both "esc_timeout_s" each point at the other.
  EXPECT_NE(ref.find("ESC_CMD_TIMO"), std::string::npos);
  EXPECT_NE(ref.find("that is safety.esc_silence_timeout_s"), std::string::npos);
  EXPECT_NE(ref.find("that is can.esc_command_timeout_s"), std::string::npos);
}

TEST(ConfigErrors, AnArrayOfTheWrongLengthSaysTheLengthWanted) {
  for (const auto& [assignment, fragment] :
       {std::pair{"control.guidance_gamma=[0.2, 0.3]", "needs 3 numbers, got an array of 2"},
        std::pair{"control.predictor_gamma=[0.2, 0.3, 0.4, 0.5, 0.6]",
                  "needs 4 numbers, got an array of 5"},
        std::pair{"can.esc_indices=[]", "needs 1 to 4 integers, got an array of 0"}}) {
    SCOPED_TRACE(assignment);
    Config c;
    try {
      apply_override(c, assignment);
      ADD_FAILURE() << "accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
  }
}

TEST(ConfigErrors, TheRangeOfEveryNumberKeyIsTheOneAdvertised) {
  const auto ref = reference();
  for (const auto& key : config_key_names()) {
    const auto& s = ref.at(key);
    const auto range = config_key_range(key);
    if (s.kind == "number" || s.kind == "integer") {
      ASSERT_TRUE(range.has_value()) << key;
      EXPECT_DOUBLE_EQ(range->lo, s.lo) << key;
      EXPECT_DOUBLE_EQ(range->hi, s.hi) << key;
    } else {
      EXPECT_FALSE(range.has_value()) << key;
    }
  }
}

TEST(ConfigErrors, AGainSetTheDesignRefusesNamesItsLoop) {
  // Gammas in range one by one, but a design that fails (if any does) must name its loop.
  for (const std::string loop : {"guidance", "feedback", "predictor"}) {
    const std::string key = "control." + loop + "_gamma";
    for (const std::string v : {"1.999", "1e-9", "1.0"}) {
      Config c;
      apply_override(c, key + "=" + (loop == "predictor" ? array_of(4, v) : array_of(3, v)));
      try {
        validate(c);
      } catch (const ConfigError& e) {
        EXPECT_EQ(e.key(), key) << e.what();
        EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
      }
    }
  }
}

}  // namespace
}  // namespace axisbench::bench
