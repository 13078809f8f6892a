// The subcommands' one argv parser: options with and without a value, positional
// arguments, --help. Declarative: a command names its options and where their values go,
// then parses once; every message starts with the command ("tagtruth run: ...") and bad
// usage exits 2 (kExitBadConfig), --help exits 0 after the command's help on stdout.
//
//   ArgParser args("tagtruth replay", " (try tagtruth replay --help)");
//   args.help(printReplayHelp).flag({"--smooth"}, smooth).option({"--csv"}, csv_path)
//       .positionals(dirs, 1, tooMany);
//   int exit_code = 0;
//   if (!args.parseOrExit(argc, argv, exit_code)) return exit_code;
//
// Arguments are taken in order, so the first bad one is the one reported.
#pragma once

#include <cstddef>
#include <cstdio>
#include <functional>
#include <initializer_list>
#include <string>
#include <vector>

namespace tagtruth::firmware {

class ArgParser {
 public:
  // A value's check and conversion: "" when the value is good, else the message that
  // follows "<command>: " (e.g. "--frames: expected a positive integer, got 'x'").
  using ValueParser = std::function<std::string(const std::string& name, const std::string& value)>;
  // The message for a positional argument past the last one accepted.
  using TooMany =
      std::function<std::string(const std::vector<std::string>& have, const std::string& extra)>;
  using MissingValue = std::function<std::string(const std::string& name)>;

  // command prefixes every message; unknown_hint follows "unknown option 'X'".
  ArgParser(std::string command, std::string unknown_hint);

  // --help and -h: print(stdout), exit 0.
  ArgParser& help(std::function<void(std::FILE*)> print);
  // An option without a value: sets out to true.
  ArgParser& flag(std::initializer_list<const char*> names, bool& out);
  // An option with a value, stored as given.
  ArgParser& option(std::initializer_list<const char*> names, std::string& out);
  // An option with a value, checked and converted by parse.
  ArgParser& option(std::initializer_list<const char*> names, ValueParser parse);
  // Positional arguments, at most max (without positionals, any argument that is not an
  // option is reported as an unknown option). too_many may be empty: "unexpected argument".
  ArgParser& positionals(std::vector<std::string>& out, std::size_t max, TooMany too_many);
  // The message for an option at the end of argv without its value (default
  // "NAME needs a value").
  ArgParser& missingValue(MissingValue message);
  // Whether "-" alone is an (unknown) option rather than a positional argument.
  ArgParser& loneDashIsOption(bool yes);

  enum class Result { kOk, kHelp, kError };
  // Parses argv[1..argc) without printing; kError with error() set.
  [[nodiscard]] Result parse(int argc, const char* const* argv);
  // The whole error line, "<command>: <message>".
  [[nodiscard]] const std::string& error() const { return error_; }

  // What the commands call: help to stdout, or the error to stderr. false when the
  // command must return exit_code (0 after help, 2 on bad usage).
  [[nodiscard]] bool parseOrExit(int argc, char** argv, int& exit_code);

 private:
  struct Option {
    std::vector<std::string> names;
    bool takes_value = false;
    bool* flag = nullptr;
    std::string* value = nullptr;
    ValueParser parse;
  };
  const Option* find(const std::string& arg) const;
  Result fail(const std::string& message);

  std::string command_;
  std::string unknown_hint_;
  std::function<void(std::FILE*)> help_;
  std::vector<Option> options_;
  std::vector<std::string>* positionals_ = nullptr;
  std::size_t max_positionals_ = 0;
  TooMany too_many_;
  MissingValue missing_value_;
  bool lone_dash_is_option_ = false;
  std::string error_;
};

}  // namespace tagtruth::firmware
