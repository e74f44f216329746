// Text formatting shared by every library and tool: numbers in messages and reports, quoting
// names in messages, JSON numbers that may be NaN, and RFC 4180 CSV fields. One home, so that a
// message, a JSON report and a CSV row print the same value the same way.
// Pure functions; thread-safe; locale-independent ('.' as the decimal point).
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace mpr::map {

/// `v` with up to `significant_digits` significant digits (printf "%.*g" in the "C" locale),
/// e.g. 0.16, 1e-05, 12345.6789; "nan", "inf", "-inf" for non-finite values.
/// significant_digits in [1, 17]. Independent of the process's locale (a decimal point, never a
/// comma, in an app that set LC_NUMERIC).
std::string Num(double v, int significant_digits = 12);
/// `v` with exactly `decimals` digits after the point (printf "%.*f" in the "C" locale),
/// decimals in [0, 17]; independent of the process's locale, as Num.
std::string FixedNum(double v, int decimals);
/// std::strtod in the "C" locale: the same grammar, white space, range handling and errno, but
/// always '.' as the decimal point, whatever LC_NUMERIC the process (an app embedding the
/// library) has set; std::strtod there reads "59.33" as 59 and stops at the point.
double StrtodC(const char* text, char** end);
/// `s` in single quotes, for names inside messages: Quote("a.h5") = "'a.h5'".
std::string Quote(const std::string& s);
/// A JSON number, or null when `v` is not finite (JSON has no NaN).
nlohmann::json NumOrNull(double v);
/// `s` as one CSV field: unchanged unless it holds a comma, quote, CR or LF; then quoted with
/// inner quotes doubled (RFC 4180).
std::string CsvField(const std::string& s);
/// Num(v) for a finite `v`, "" (an empty CSV field = unknown) otherwise.
std::string CsvNum(double v);
/// Whether `s` is well-formed UTF-8 (no overlong forms, surrogates or code points beyond
/// U+10FFFF). Map files and JSON hold text as UTF-8; a Latin-1 file name is not.
bool IsValidUtf8(const std::string& s);
/// `j` as one line of JSON text (dump()), with any byte sequence that is not UTF-8 (a query
/// image's Latin-1 name) replaced by U+FFFD instead of failing the whole output.
std::string JsonText(const nlohmann::json& j, int indent = -1);

}  // namespace mpr::map
