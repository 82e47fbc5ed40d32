#include "spacevla/policy/dataset_statistics.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <sstream>

namespace spacevla::policy {

namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& source, const std::string& field, const std::string& what) {
  throw DatasetStatisticsError(source + ": " + field + ": " + what);
}

std::vector<double> read_numbers(const json& block, const std::string& source, const std::string& path,
                                 const char* name) {
  const std::string field = path + "." + name;
  const auto it = block.find(name);
  if (it == block.end()) fail(source, field, "missing");
  if (!it->is_array()) fail(source, field, std::string("is ") + it->type_name() + ", expected an array of numbers");
  std::vector<double> out;
  out.reserve(it->size());
  for (std::size_t i = 0; i < it->size(); ++i) {
    const json& v = (*it)[i];
    if (!v.is_number()) fail(source, field + "[" + std::to_string(i) + "]", std::string("is ") + v.type_name() + ", expected a number");
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(source, field + "[" + std::to_string(i) + "]", "is not finite");
    out.push_back(d);
  }
  return out;
}

NormStatistics read_block(const json& entry, const std::string& source, const std::string& key_path, const char* name) {
  const std::string path = key_path + "." + name;
  const json& block = entry.at(name);
  if (!block.is_object()) fail(source, path, std::string("is ") + block.type_name() + ", expected an object");
  NormStatistics s;
  s.mean = read_numbers(block, source, path, "mean");
  s.std = read_numbers(block, source, path, "std");
  s.min = read_numbers(block, source, path, "min");
  s.max = read_numbers(block, source, path, "max");
  s.q01 = read_numbers(block, source, path, "q01");
  s.q99 = read_numbers(block, source, path, "q99");
  const std::size_t d = s.q01.size();
  if (d == 0) fail(source, path + ".q01", "is empty");
  const std::pair<const char*, const std::vector<double>*> others[] = {
      {"mean", &s.mean}, {"std", &s.std}, {"min", &s.min}, {"max", &s.max}, {"q99", &s.q99}};
  for (const auto& [field, values] : others)
    if (values->size() != d)
      fail(source, path + "." + field, std::to_string(values->size()) + " values, expected " + std::to_string(d) + " like " + path + ".q01");
  for (std::size_t i = 0; i < d; ++i)
    if (s.q01[i] > s.q99[i])
      fail(source, path + ".q01[" + std::to_string(i) + "]", "is above q99[" + std::to_string(i) + "] (" +
                                                                 std::to_string(s.q01[i]) + " > " + std::to_string(s.q99[i]) + ")");
  const auto mask = block.find("mask");
  if (mask == block.end()) {
    s.mask.assign(d, true);  // OpenVLA's default
  } else {
    if (!mask->is_array()) fail(source, path + ".mask", std::string("is ") + mask->type_name() + ", expected an array of booleans");
    if (mask->size() != d)
      fail(source, path + ".mask", std::to_string(mask->size()) + " values, expected " + std::to_string(d) + " like " + path + ".q01");
    for (std::size_t i = 0; i < d; ++i) {
      if (!(*mask)[i].is_boolean())
        fail(source, path + ".mask[" + std::to_string(i) + "]", std::string("is ") + (*mask)[i].type_name() + ", expected a boolean");
      s.mask.push_back((*mask)[i].get<bool>());
    }
  }
  return s;
}

std::size_t read_count(const json& entry, const std::string& source, const std::string& path, const char* name) {
  const auto it = entry.find(name);
  if (it == entry.end()) fail(source, path + "." + name, "missing");
  if (!it->is_number_integer() || it->get<long long>() < 0)
    fail(source, path + "." + name, "is " + it->dump() + ", expected a non-negative integer");
  return it->get<std::size_t>();
}

std::string quoted_keys(const std::vector<std::string>& keys) {
  std::string s;
  for (const std::string& k : keys) s += (s.empty() ? "'" : ", '") + k + "'";
  return s.empty() ? "none" : s;
}

}  // namespace

DatasetStatistics DatasetStatistics::load(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw DatasetStatisticsError(path + ": cannot read the dataset statistics file");
  std::ostringstream text;
  text << in.rdbuf();
  return parse(text.str(), path);
}

DatasetStatistics DatasetStatistics::parse(const std::string& json_text, const std::string& source) {
  json root;
  try {
    root = json::parse(json_text);
  } catch (const json::parse_error& e) {
    throw DatasetStatisticsError(source + ": not JSON (" + e.what() + ")");
  }
  if (!root.is_object()) fail(source, "(top level)", std::string("is ") + root.type_name() + ", expected an object {unnorm_key: statistics}");
  if (root.empty()) fail(source, "(top level)", "holds no unnorm_key");
  DatasetStatistics out;
  out.source_ = source;
  for (const auto& [key, entry] : root.items()) {
    const std::string path = "[\"" + key + "\"]";
    if (!entry.is_object()) fail(source, path, std::string("is ") + entry.type_name() + ", expected an object");
    if (!entry.contains("action")) fail(source, path + ".action", "missing");
    DatasetStatisticsEntry e;
    e.action = read_block(entry, source, path, "action");
    if (entry.contains("proprio")) e.proprio = read_block(entry, source, path, "proprio");
    e.num_transitions = read_count(entry, source, path, "num_transitions");
    e.num_trajectories = read_count(entry, source, path, "num_trajectories");
    out.entries_.emplace(key, std::move(e));
  }
  return out;
}

std::vector<std::string> DatasetStatistics::keys() const {
  std::vector<std::string> k;
  for (const auto& [key, entry] : entries_) k.push_back(key);
  return k;
}

std::string DatasetStatistics::resolve(const std::string& unnorm_key) const {
  if (unnorm_key.empty()) {
    if (entries_.size() == 1) return entries_.begin()->first;
    throw UnknownUnnormKeyError("unnorm_key is empty and " + source_ + " holds " + std::to_string(entries_.size()) +
                                " keys: name one of " + quoted_keys(keys()));
  }
  if (entries_.count(unnorm_key) == 0) {
    const std::string shown = unnorm_key.size() > 64 ? unnorm_key.substr(0, 64) + "..." : unnorm_key;
    throw UnknownUnnormKeyError("unnorm_key '" + shown + "' is not in " + source_ + " (its keys: " + quoted_keys(keys()) + ")");
  }
  return unnorm_key;
}

const DatasetStatisticsEntry& DatasetStatistics::at(const std::string& unnorm_key) const {
  return entries_.at(resolve(unnorm_key));
}

}  // namespace spacevla::policy
