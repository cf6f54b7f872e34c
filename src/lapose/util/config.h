// Configuration files: YAML or JSON in, one JSON tree inside.
//
// Options structs serialise to nlohmann::json; YAML is read through OpenCV's
// cv::FileStorage (already a dependency, and what calibration files use), so
// no extra YAML library is needed. Reading is strict: an unknown key is an
// error naming the key and the file, because a misspelt option that is silently
// ignored produces a silently wrong dataset.
#pragma once

#include <nlohmann/json.hpp>
#include <set>
#include <string>

namespace lapose {

using Json = nlohmann::json;

// Loads a .yaml/.yml/.json file (format from the content: JSON when it starts
// with '{'). Throws InputError with the path on a missing or malformed file.
Json LoadConfigFile(const std::string& path);

// Writes `j` as block YAML (readable by LoadConfigFile and by cv::FileStorage).
std::string ToYaml(const Json& j);

// Reads the members of one JSON object into typed fields and refuses unknown
// keys. `where` names the object in messages ("generate config: tool").
class JsonFields {
 public:
  JsonFields(const Json& j, std::string where);

  template <typename T>
  void Get(const char* key, T* value) {
    seen_.insert(key);
    if (!j_.contains(key)) return;
    try {
      *value = j_.at(key).get<T>();
    } catch (const nlohmann::json::exception&) {
      Fail(key, j_.at(key));
    }
  }
  // Same, for a nested object read by `read(sub_json, where)`.
  template <typename F>
  void GetObject(const char* key, F&& read) {
    seen_.insert(key);
    if (!j_.contains(key)) return;
    read(j_.at(key), where_ + "." + key);
  }
  // Throws InputError listing every key that no Get() asked for.
  void Finish() const;

 private:
  [[noreturn]] void Fail(const char* key, const Json& value) const;
  const Json& j_;
  std::string where_;
  std::set<std::string> seen_;
};

}  // namespace lapose
