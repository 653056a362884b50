// One schema per config struct (STYLE.md rule 10): every field has a key, type, default,
// unit, range and description; the same schema parses YAML into the typed struct, rejects
// unknown keys, reports every error with file:line, field path and value, and renders the
// reference documentation. Nothing else reads YAML.
//
//   Schema<Intrinsics> s("intrinsics", "Pinhole intrinsics of the undistorted image.");
//   s.number(&Intrinsics::fx, {.key = "fx", .unit = "px", .min = 1, .max = 1e5,
//                               .required = true, .description = "Focal length along x."});
//
// Nested objects accept either an inline mapping or a string: the path of another YAML file
// (relative to the file that names it) holding that object, so a site can be shared.
#pragma once

#include <array>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <yaml-cpp/yaml.h>

#include "common/core/result.hpp"

namespace livemap::config {

// Where parsing is: the file (for messages and relative paths) and the errors found so far.
class ParseContext {
 public:
  explicit ParseContext(std::filesystem::path file) : file_(std::move(file)) {}

  const std::filesystem::path& file() const { return file_; }
  std::filesystem::path base_dir() const { return file_.parent_path(); }
  std::filesystem::path resolve(const std::string& p) const;

  void error(const YAML::Node& at, const std::string& field, const std::string& message);
  void error_here(const std::string& field, const std::string& message);  // no position
  bool ok() const { return errors_.empty(); }
  const std::vector<std::string>& errors() const { return errors_; }
  void adopt(const ParseContext& nested) {
    errors_.insert(errors_.end(), nested.errors_.begin(), nested.errors_.end());
  }

 private:
  std::filesystem::path file_;
  std::vector<std::string> errors_;
};

// Documentation of one field, for the generated reference.
struct FieldDoc {
  std::string key;
  std::string type;
  std::string unit;
  std::string default_text;  // empty with required = true
  std::string range;
  std::string description;
  bool required = false;
  std::string nested;        // name of the nested schema, if any
};

struct NumberOpts {
  std::string key;
  std::string unit;
  std::optional<double> min;
  std::optional<double> max;
  bool min_exclusive = false;
  std::optional<double> def;
  bool required = false;
  std::string description;
};

struct TextOpts {
  std::string key;
  std::optional<std::string> def;
  bool required = false;
  std::size_t max_length = 256;
  std::string allowed_chars;  // empty: any printable; otherwise each char must be in this set
  std::string description;
};

struct FlagOpts {
  std::string key;
  bool def = false;
  std::string description;
};

struct PathOpts {
  std::string key;
  std::optional<std::string> def;  // empty string: not set
  bool required = false;
  bool must_exist = false;
  std::string description;
};

struct VectorOpts {
  std::string key;
  std::string unit;
  std::size_t size = 0;  // exact number of elements
  std::optional<double> min;
  std::optional<double> max;
  bool required = false;
  std::optional<std::vector<double>> def;
  std::string description;
};

struct ObjectOpts {
  std::string key;
  bool required = false;  // optional objects take the nested schema's defaults
  std::string description;
};

struct ListOpts {
  std::string key;
  std::size_t min_items = 0;
  std::size_t max_items = 10'000;
  std::string description;
};

struct PointsOpts {
  std::string key;
  std::string unit;
  std::size_t min_items = 0;
  std::size_t max_items = 1'000;
  std::string description;
};

template <class E>
struct ChoiceOpts {
  std::string key;
  std::vector<std::pair<std::string, E>> choices;
  std::optional<E> def;
  bool required = false;
  std::string description;
};

class SchemaBase {
 public:
  virtual ~SchemaBase() = default;
  const std::string& name() const { return name_; }
  const std::string& description() const { return description_; }
  const std::vector<FieldDoc>& docs() const { return docs_; }
  const std::vector<const SchemaBase*>& children() const { return children_; }

 protected:
  SchemaBase(std::string name, std::string description)
      : name_(std::move(name)), description_(std::move(description)) {}
  std::string name_;
  std::string description_;
  std::vector<FieldDoc> docs_;
  std::vector<const SchemaBase*> children_;
};

std::string format_number(double v);
std::string range_text(const std::optional<double>& min, const std::optional<double>& max,
                       bool min_exclusive);
std::string describe_value(const YAML::Node& node);

// Helpers for the typed readers below; they report into ctx and return nullopt on error.
std::optional<double> read_double(const YAML::Node& n, const std::string& path, ParseContext& ctx);
std::optional<int64_t> read_integer(const YAML::Node& n, const std::string& path, ParseContext& ctx);
std::optional<bool> read_bool(const YAML::Node& n, const std::string& path, ParseContext& ctx);
std::optional<std::string> read_text(const YAML::Node& n, const std::string& path, ParseContext& ctx);
bool check_range(double v, const NumberOpts& o, const YAML::Node& n, const std::string& path,
                 ParseContext& ctx);
// Loads a YAML file; errors go into ctx. Used for nested objects named by path.
std::optional<YAML::Node> load_yaml_file(const std::filesystem::path& file, ParseContext& ctx,
                                         const std::string& field);

template <class T>
class Schema final : public SchemaBase {
 public:
  using Check = std::function<void(const T&, const std::string& path,
                                   const std::function<void(const std::string& field,
                                                            const std::string& msg)>& fail)>;

  Schema(std::string name, std::string description)
      : SchemaBase(std::move(name), std::move(description)) {}

  template <class V>
  Schema& number(V T::*member, NumberOpts o) {
    static_assert(std::is_arithmetic_v<V> && !std::is_same_v<V, bool>);
    FieldDoc d{o.key, std::is_integral_v<V> ? "integer" : "number", o.unit,
               o.def ? format_number(*o.def) : "", range_text(o.min, o.max, o.min_exclusive),
               o.description, o.required, ""};
    if constexpr (std::is_integral_v<V>) {
      // The type's own limits bound the range even when the schema gives none.
      if (!o.min) o.min = static_cast<double>(std::numeric_limits<V>::min());
      if (!o.max) o.max = static_cast<double>(std::numeric_limits<V>::max());
    }
    add(std::move(d), o.required,
        [member, o](T& t) { if (o.def) t.*member = static_cast<V>(*o.def); },
        [member, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          std::optional<double> v;
          if constexpr (std::is_integral_v<V>) {
            auto i = read_integer(n, path, ctx);
            if (i) v = static_cast<double>(*i);
          } else {
            v = read_double(n, path, ctx);
          }
          if (v && check_range(*v, o, n, path, ctx)) t.*member = static_cast<V>(*v);
        });
    return *this;
  }

  Schema& text(std::string T::*member, TextOpts o) {
    std::string range = "at most " + std::to_string(o.max_length) + " characters";
    if (!o.allowed_chars.empty()) range += " of [" + o.allowed_chars + "]";
    add(FieldDoc{o.key, "string", "", o.def ? "\"" + *o.def + "\"" : "", range, o.description,
                 o.required, ""},
        o.required, [member, o](T& t) { if (o.def) t.*member = *o.def; },
        [member, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          auto s = read_text(n, path, ctx);
          if (!s) return;
          if (s->size() > o.max_length) {
            ctx.error(n, path, "is " + std::to_string(s->size()) + " characters long; the limit is " +
                                   std::to_string(o.max_length));
            return;
          }
          if (o.required && s->empty()) {
            ctx.error(n, path, "must not be empty");
            return;
          }
          if (!o.allowed_chars.empty()) {
            for (char c : *s) {
              if (o.allowed_chars.find(c) == std::string::npos) {
                ctx.error(n, path, "value \"" + *s + "\" has the character '" + std::string(1, c) +
                                       "'; allowed: " + o.allowed_chars);
                return;
              }
            }
          }
          t.*member = std::move(*s);
        });
    return *this;
  }

  Schema& flag(bool T::*member, FlagOpts o) {
    add(FieldDoc{o.key, "bool", "", o.def ? "true" : "false", "", o.description, false, ""}, false,
        [member, o](T& t) { t.*member = o.def; },
        [member](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          if (auto b = read_bool(n, path, ctx)) t.*member = *b;
        });
    return *this;
  }

  // A file path; relative paths are resolved against the directory of the config file.
  Schema& path(std::filesystem::path T::*member, PathOpts o) {
    add(FieldDoc{o.key, "path", "", o.def ? "\"" + *o.def + "\"" : "",
                 o.must_exist ? "must exist" : "", o.description, o.required, ""},
        o.required,
        [member, o](T& t) { if (o.def) t.*member = *o.def; },
        [member, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          auto s = read_text(n, path, ctx);
          if (!s) return;
          if (s->empty()) {
            if (o.required) ctx.error(n, path, "must not be empty");
            t.*member = std::filesystem::path();
            return;
          }
          auto resolved = ctx.resolve(*s);
          std::error_code ec;
          if (o.must_exist && !std::filesystem::exists(resolved, ec)) {
            ctx.error(n, path, "file \"" + resolved.string() + "\" does not exist");
            return;
          }
          t.*member = std::move(resolved);
        });
    return *this;
  }

  Schema& vector(std::vector<double> T::*member, VectorOpts o) {
    add(FieldDoc{o.key, "list of " + std::to_string(o.size) + " numbers", o.unit,
                 o.def ? join_numbers(*o.def) : "", range_text(o.min, o.max, false), o.description,
                 o.required, ""},
        o.required, [member, o](T& t) { if (o.def) t.*member = *o.def; },
        [member, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          if (!n.IsSequence() || n.size() != o.size) {
            ctx.error(n, path, "must be a list of " + std::to_string(o.size) + " numbers, got " +
                                   describe_value(n));
            return;
          }
          std::vector<double> out;
          NumberOpts range{o.key, o.unit, o.min, o.max, false, std::nullopt, false, ""};
          for (std::size_t i = 0; i < n.size(); ++i) {
            const std::string p = path + "[" + std::to_string(i) + "]";
            auto v = read_double(n[i], p, ctx);
            if (!v || !check_range(*v, range, n[i], p, ctx)) return;
            out.push_back(*v);
          }
          t.*member = std::move(out);
        });
    return *this;
  }

  // A list of [x, y] pairs (polygons, lines).
  Schema& points(std::vector<std::array<double, 2>> T::*member, PointsOpts o) {
    add(FieldDoc{o.key, "list of [x, y]", o.unit, "[]",
                 std::to_string(o.min_items) + " to " + std::to_string(o.max_items) + " points",
                 o.description, o.min_items > 0, ""},
        o.min_items > 0, [](T&) {},
        [member, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          if (!n.IsSequence() || n.size() < o.min_items || n.size() > o.max_items) {
            ctx.error(n, path, "must be a list of " + std::to_string(o.min_items) + " to " +
                                   std::to_string(o.max_items) + " [x, y] points, got " +
                                   describe_value(n));
            return;
          }
          std::vector<std::array<double, 2>> out;
          for (std::size_t i = 0; i < n.size(); ++i) {
            const std::string p = path + "[" + std::to_string(i) + "]";
            if (!n[i].IsSequence() || n[i].size() != 2) {
              ctx.error(n[i], p, "must be a pair [x, y], got " + describe_value(n[i]));
              return;
            }
            auto x = read_double(n[i][0], p + "[0]", ctx);
            auto y = read_double(n[i][1], p + "[1]", ctx);
            if (!x || !y) return;
            out.push_back({*x, *y});
          }
          t.*member = std::move(out);
        });
    return *this;
  }

  template <class E>
  Schema& choice(E T::*member, ChoiceOpts<E> o) {
    std::string names;
    std::string def_name;
    for (const auto& [name, value] : o.choices) {
      names += (names.empty() ? "" : " | ") + name;
      if (o.def && value == *o.def) def_name = name;
    }
    add(FieldDoc{o.key, "one of: " + names, "", def_name.empty() ? "" : "\"" + def_name + "\"", "",
                 o.description, o.required, ""},
        o.required, [member, o](T& t) { if (o.def) t.*member = *o.def; },
        [member, o, names](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          auto s = read_text(n, path, ctx);
          if (!s) return;
          for (const auto& [name, value] : o.choices) {
            if (name == *s) {
              t.*member = value;
              return;
            }
          }
          ctx.error(n, path, "value \"" + *s + "\" is not one of: " + names);
        });
    return *this;
  }

  // A nested object: an inline mapping, or the path of a YAML file holding it.
  template <class U>
  Schema& object(U T::*member, const Schema<U>& schema, ObjectOpts o) {
    children_.push_back(&schema);
    add(FieldDoc{o.key, "object", "", o.required ? "" : "(defaults)", "", o.description, o.required,
                 schema.name()},
        o.required, [member, &schema](T& t) { schema.apply_defaults(t.*member); },
        [member, &schema](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          if (n.IsScalar()) {
            auto file = ctx.resolve(n.as<std::string>());
            ParseContext nested(file);
            auto loaded = load_yaml_file(file, nested, path);
            if (loaded) schema.parse(*loaded, t.*member, "", nested);
            ctx.adopt(nested);
            return;
          }
          schema.parse(n, t.*member, path, ctx);
        });
    return *this;
  }

  template <class U>
  Schema& list(std::vector<U> T::*member, const Schema<U>& schema, ListOpts o) {
    children_.push_back(&schema);
    add(FieldDoc{o.key, "list of objects", "", o.min_items > 0 ? "" : "[]",
                 std::to_string(o.min_items) + " to " + std::to_string(o.max_items) + " items",
                 o.description, o.min_items > 0, schema.name()},
        o.min_items > 0, [](T&) {},
        [member, &schema, o](const YAML::Node& n, T& t, const std::string& path, ParseContext& ctx) {
          if (!n.IsSequence()) {
            ctx.error(n, path, "must be a list, got " + describe_value(n));
            return;
          }
          if (n.size() < o.min_items || n.size() > o.max_items) {
            ctx.error(n, path, "has " + std::to_string(n.size()) + " items; allowed " +
                                   std::to_string(o.min_items) + " to " + std::to_string(o.max_items));
            return;
          }
          std::vector<U> out(n.size());
          for (std::size_t i = 0; i < n.size(); ++i) {
            schema.parse(n[i], out[i], path + "[" + std::to_string(i) + "]", ctx);
          }
          t.*member = std::move(out);
        });
    return *this;
  }

  // A cross-field rule, run after the fields parsed without error.
  Schema& check(Check c) {
    checks_.push_back(std::move(c));
    return *this;
  }

  void apply_defaults(T& t) const {
    for (const auto& f : fields_) f.apply_default(t);
  }

  // Parses a mapping into t (defaults first). `path` is the field path of this object.
  void parse(const YAML::Node& node, T& t, const std::string& path, ParseContext& ctx) const {
    apply_defaults(t);
    if (!node.IsMap()) {
      if (node.IsNull()) {
        // An empty object takes its defaults, unless something is required.
      } else {
        ctx.error(node, path.empty() ? name_ : path, "must be a mapping, got " + describe_value(node));
        return;
      }
    }
    const std::size_t errors_before = ctx.errors().size();
    if (node.IsMap()) {
      std::set<std::string> seen;
      for (const auto& kv : node) {
        if (!kv.first.IsScalar()) {
          ctx.error(kv.first, path.empty() ? name_ : path, "a key must be a plain name, got " + describe_value(kv.first));
          continue;
        }
        const std::string key = kv.first.as<std::string>();
        // YAML forbids duplicate keys, and yaml-cpp keeps one silently: say which.
        if (!seen.insert(key).second) {
          ctx.error(kv.first, join(path, key), "appears twice in this mapping");
          continue;
        }
        if (!find(key)) {
          std::string known;
          for (const auto& f : fields_) known += (known.empty() ? "" : ", ") + f.doc.key;
          ctx.error(kv.first, join(path, key), "unknown key (known keys: " + known + ")");
        }
      }
    }
    for (const auto& f : fields_) {
      const std::string p = join(path, f.doc.key);
      const YAML::Node child = node.IsMap() ? node[f.doc.key] : YAML::Node();
      if (!child.IsDefined() || child.IsNull()) {
        if (f.required) ctx.error(node, p, "is required (" + f.doc.description + ")");
        continue;
      }
      f.parse(child, t, p, ctx);
    }
    if (ctx.errors().size() == errors_before) {
      for (const auto& c : checks_) {
        c(t, path, [&](const std::string& field, const std::string& msg) {
          ctx.error(node, join(path, field), msg);
        });
      }
    }
  }

 private:
  struct Field {
    FieldDoc doc;
    bool required;
    std::function<void(T&)> apply_default;
    std::function<void(const YAML::Node&, T&, const std::string&, ParseContext&)> parse;
  };

  static std::string join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }
  static std::string join_numbers(const std::vector<double>& v) {
    std::string s = "[";
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + format_number(v[i]);
    return s + "]";
  }
  const Field* find(const std::string& key) const {
    for (const auto& f : fields_) {
      if (f.doc.key == key) return &f;
    }
    return nullptr;
  }
  void add(FieldDoc doc, bool required, std::function<void(T&)> def,
           std::function<void(const YAML::Node&, T&, const std::string&, ParseContext&)> parse) {
    docs_.push_back(doc);
    fields_.push_back(Field{std::move(doc), required, std::move(def), std::move(parse)});
  }

  std::vector<Field> fields_;
  std::vector<Check> checks_;
};

// Parses a whole document. Errors are joined, one per line, into an kInvalidArgument Error.
template <class T>
Result<T> parse_document(const Schema<T>& schema, const YAML::Node& root,
                         const std::filesystem::path& file) {
  ParseContext ctx(file);
  T out{};
  schema.parse(root, out, "", ctx);
  if (!ctx.ok()) {
    std::string msg = "invalid config " + file.string() + ":";
    for (const auto& e : ctx.errors()) msg += "\n  " + e;
    return make_error(ErrorCode::kInvalidArgument, msg);
  }
  return out;
}

// Applies "a.b.c=value" overrides (value parsed as YAML) to a document before parsing.
Status apply_override(YAML::Node& root, const std::string& assignment);

// Loads a file, applies the overrides, parses with the schema.
template <class T>
Result<T> load_file(const Schema<T>& schema, const std::filesystem::path& file,
                    const std::vector<std::string>& overrides = {}) {
  ParseContext ctx(file);
  auto root = load_yaml_file(file, ctx, "");
  if (!root) return make_error(ErrorCode::kInvalidArgument, ctx.errors().front());
  for (const auto& o : overrides) {
    if (auto st = apply_override(*root, o); !st) return std::move(st).error();
  }
  return parse_document(schema, *root, file);
}

// Markdown reference of a schema and all schemas below it, each once.
std::string reference_markdown(const std::vector<const SchemaBase*>& roots, const std::string& title);

}  // namespace livemap::config
