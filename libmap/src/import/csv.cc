#include "csv.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "mpr/map/core/file_util.h"
#include "mpr/map/core/text_format.h"

namespace mpr::map::internal {

Result<std::vector<CsvRecord>> ParseCsv(const std::string& text, const std::string& name,
                                        char delimiter, std::vector<std::string>* comments) {
  std::vector<CsvRecord> records;
  size_t i = 0;
  const size_t n = text.size();
  if (n >= 3 && static_cast<unsigned char>(text[0]) == 0xEF &&
      static_cast<unsigned char>(text[1]) == 0xBB && static_cast<unsigned char>(text[2]) == 0xBF) {
    i = 3;
  }
  int line = 1;
  const bool tab = delimiter == '\t';
  auto is_trim = [tab](char c) { return c == ' ' || (!tab && c == '\t'); };
  auto trim = [&](const std::string& s) {
    size_t b = 0, e = s.size();
    while (b < e && is_trim(s[b])) ++b;
    while (e > b && is_trim(s[e - 1])) --e;
    return s.substr(b, e - b);
  };
  while (i < n) {
    // Start of a record: skip comment and blank lines, ended as records are (LF, CRLF or a
    // bare CR).
    size_t eol = text.find_first_of("\r\n", i);
    if (eol == std::string::npos) eol = n;
    const std::string raw = text.substr(i, eol - i);
    const size_t next_line =
        eol + (eol + 1 < n && text[eol] == '\r' && text[eol + 1] == '\n' ? 2 : 1);
    const std::string trimmed = trim(raw);
    if (trimmed.empty() || (!raw.empty() && raw[0] == '#')) {
      if (comments && !raw.empty() && raw[0] == '#') {
        std::string c = raw.substr(1);
        size_t b = c.find_first_not_of(" \t");
        comments->push_back(b == std::string::npos ? "" : c.substr(b));
      }
      i = next_line;
      ++line;
      continue;
    }
    CsvRecord rec;
    rec.line = line;
    std::string field;
    bool quoted = false;
    bool after_quote = false;
    bool done = false;
    while (!done) {
      if (i >= n) {
        done = true;
        break;
      }
      const char c = text[i];
      if (quoted) {
        if (c == '"') {
          if (i + 1 < n && text[i + 1] == '"') {
            field += '"';
            i += 2;
          } else {
            quoted = false;
            after_quote = true;
            ++i;
          }
        } else {
          if (c == '\n') ++line;
          field += c;
          ++i;
        }
        continue;
      }
      if (c == delimiter) {
        rec.fields.push_back(after_quote ? field : trim(field));
        field.clear();
        after_quote = false;
        ++i;
      } else if (c == '\n' || c == '\r') {
        if (c == '\r' && i + 1 < n && text[i + 1] == '\n') ++i;
        ++i;
        done = true;
      } else if (after_quote) {
        if (!is_trim(c)) {
          return Status::ParseError(name + ":" + std::to_string(line) +
                                    ": text after the closing quote of a field");
        }
        ++i;
      } else if (c == '"' && trim(field).empty()) {
        field.clear();
        quoted = true;
        ++i;
      } else {
        field += c;
        ++i;
      }
    }
    if (quoted) {
      return Status::ParseError(name + ":" + std::to_string(rec.line) +
                                ": quoted field is not terminated");
    }
    rec.fields.push_back(after_quote ? field : trim(field));
    records.push_back(std::move(rec));
    ++line;
  }
  return records;
}

Result<std::vector<CsvRecord>> ReadCsvFile(const std::string& path, char delimiter,
                                           std::vector<std::string>* comments) {
  MPR_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseCsv(text, path, delimiter, comments);
}

Status CheckFieldCount(const std::string& path, const CsvRecord& record, const CsvRecord& header) {
  if (record.fields.size() == header.fields.size()) return Status::Ok();
  return Status::ParseError(path + ":" + std::to_string(record.line) + ": " +
                            std::to_string(record.fields.size()) + " fields, but the header has " +
                            std::to_string(header.fields.size()));
}

std::string CsvQuote(const std::string& field, char delimiter) {
  bool need = field.find_first_of(std::string("\"\r\n") + delimiter) != std::string::npos;
  if (!field.empty() && (field[0] == '#' || field.front() == ' ' || field.back() == ' ' ||
                         field.front() == '\t' || field.back() == '\t')) {
    need = true;
  }
  if (!need) return field;
  std::string out = "\"";
  for (char c : field) {
    if (c == '"') out += '"';
    out += c;
  }
  out += '"';
  return out;
}

bool ParseDouble(const std::string& s, double* out, bool allow_nonfinite) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const double v = StrtodC(s.c_str(), &end);
  if (end != s.c_str() + s.size()) return false;
  if (errno == ERANGE && std::isinf(v)) return false;
  if (!allow_nonfinite && !std::isfinite(v)) return false;
  // strtod accepts hex floats; refuse them in data files (they are almost surely a mistake).
  if (s.find_first_of("xX") != std::string::npos) return false;
  *out = v;
  return true;
}

bool ParseInt64(const std::string& s, int64_t* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (end != s.c_str() + s.size() || errno == ERANGE) return false;
  *out = static_cast<int64_t>(v);
  return true;
}

std::string FormatDouble(double v) {
  if (std::isnan(v)) return "";
  std::string out;
  for (int precision = 15; precision <= 17; ++precision) {
    out = Num(v, precision);
    if (StrtodC(out.c_str(), nullptr) == v) break;
  }
  return out;
}

}  // namespace mpr::map::internal
