// Private: a small strict CSV reader (RFC 4180 plus comments) and number parsing for importers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mpr/map/core/status.h"

namespace mpr::map::internal {

/// One record of a CSV file with the (1-based) line it starts on.
struct CsvRecord {
  int line = 0;
  std::vector<std::string> fields;
};

/// Parses CSV text: fields separated by `delimiter`; a field may be quoted with '"' (a doubled
/// quote inside is a literal quote; delimiters and newlines inside quotes are data). Unquoted
/// fields are trimmed of spaces and tabs (unless the delimiter is a tab, then only spaces).
/// Blank lines and lines whose first character is '#' (outside quotes) are skipped; the text of
/// such comment lines (without '#', trimmed) goes into `comments` when non-null. Handles
/// CRLF and a UTF-8 byte-order mark. Error: unterminated quote, text after a closing quote;
/// the message starts with "<name>:<line>: ".
Result<std::vector<CsvRecord>> ParseCsv(const std::string& text, const std::string& name,
                                        char delimiter = ',',
                                        std::vector<std::string>* comments = nullptr);

/// Reads and parses a file (ReadFileToString + ParseCsv).
Result<std::vector<CsvRecord>> ReadCsvFile(const std::string& path, char delimiter = ',',
                                           std::vector<std::string>* comments = nullptr);

/// OK when `record` has as many fields as `header`; else a ParseError
/// "<path>:<line>: N fields, but the header has M".
Status CheckFieldCount(const std::string& path, const CsvRecord& record, const CsvRecord& header);

/// Quotes a field for writing if it contains the delimiter, a quote, a newline, leading or
/// trailing spaces, or starts with '#'.
std::string CsvQuote(const std::string& field, char delimiter = ',');

/// Parses a whole field as a double (strtod; leading/trailing spaces are not allowed since the
/// reader trims). "nan"/"inf" spellings are refused unless allow_nonfinite. False on failure.
bool ParseDouble(const std::string& s, double* out, bool allow_nonfinite = false);
/// Parses a whole field as a base-10 int64. False on failure.
bool ParseInt64(const std::string& s, int64_t* out);

/// Shortest decimal text that parses back to exactly `v` ("" for NaN).
std::string FormatDouble(double v);

}  // namespace mpr::map::internal
