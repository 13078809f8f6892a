#include "app/args.hpp"

#include "config/config.hpp"

namespace tagtruth::firmware {

ArgParser::ArgParser(std::string command, std::string unknown_hint)
    : command_(std::move(command)), unknown_hint_(std::move(unknown_hint)) {}

ArgParser& ArgParser::help(std::function<void(std::FILE*)> print) {
  help_ = std::move(print);
  return *this;
}

ArgParser& ArgParser::flag(std::initializer_list<const char*> names, bool& out) {
  Option o;
  o.names.assign(names.begin(), names.end());
  o.flag = &out;
  options_.push_back(std::move(o));
  return *this;
}

ArgParser& ArgParser::option(std::initializer_list<const char*> names, std::string& out) {
  Option o;
  o.names.assign(names.begin(), names.end());
  o.takes_value = true;
  o.value = &out;
  options_.push_back(std::move(o));
  return *this;
}

ArgParser& ArgParser::option(std::initializer_list<const char*> names, ValueParser parse) {
  Option o;
  o.names.assign(names.begin(), names.end());
  o.takes_value = true;
  o.parse = std::move(parse);
  options_.push_back(std::move(o));
  return *this;
}

ArgParser& ArgParser::positionals(std::vector<std::string>& out, std::size_t max,
                                  TooMany too_many) {
  positionals_ = &out;
  max_positionals_ = max;
  too_many_ = std::move(too_many);
  return *this;
}

ArgParser& ArgParser::missingValue(MissingValue message) {
  missing_value_ = std::move(message);
  return *this;
}

ArgParser& ArgParser::loneDashIsOption(bool yes) {
  lone_dash_is_option_ = yes;
  return *this;
}

const ArgParser::Option* ArgParser::find(const std::string& arg) const {
  for (const Option& o : options_)
    for (const std::string& n : o.names)
      if (n == arg) return &o;
  return nullptr;
}

ArgParser::Result ArgParser::fail(const std::string& message) {
  error_ = command_ + ": " + message;
  return Result::kError;
}

ArgParser::Result ArgParser::parse(int argc, const char* const* argv) {
  error_.clear();
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (help_ && (a == "--help" || a == "-h")) return Result::kHelp;
    const Option* o = find(a);
    if (o == nullptr) {
      const bool looks_like_option =
          !a.empty() && a[0] == '-' && (a.size() > 1 || lone_dash_is_option_);
      if (positionals_ == nullptr || looks_like_option)
        return fail("unknown option '" + a + "'" + unknown_hint_);
      if (positionals_->size() >= max_positionals_)
        return fail(too_many_ ? too_many_(*positionals_, a) : "unexpected argument '" + a + "'");
      positionals_->push_back(a);
      continue;
    }
    if (!o->takes_value) {
      *o->flag = true;
      continue;
    }
    if (i + 1 >= argc) return fail(missing_value_ ? missing_value_(a) : a + " needs a value");
    const std::string v = argv[++i];
    if (o->value != nullptr) {
      *o->value = v;
      continue;
    }
    const std::string problem = o->parse(a, v);
    if (!problem.empty()) return fail(problem);
  }
  return Result::kOk;
}

bool ArgParser::parseOrExit(int argc, char** argv, int& exit_code) {
  switch (parse(argc, argv)) {
    case Result::kOk:
      return true;
    case Result::kHelp:
      help_(stdout);
      exit_code = kExitOk;
      return false;
    case Result::kError:
      std::fprintf(stderr, "%s\n", error_.c_str());
      exit_code = kExitBadConfig;
      return false;
  }
  return true;
}

}  // namespace tagtruth::firmware
