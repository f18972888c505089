#include "client/tables.h"

#include <algorithm>

#include "common/base/printable.h"

namespace tells {
namespace {

// Cells hold texts users typed (names, errors): nothing in them reaches the terminal raw.
std::string CsvEscape(const std::string& raw) {
  std::string s = Printable(raw);
  if (s.find_first_of(",\"") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

// Display width of UTF-8 text (code points; the tables have no wide characters).
size_t Width(const std::string& s) {
  size_t n = 0;
  for (unsigned char c : s) n += (c & 0xc0) != 0x80;
  return n;
}

}  // namespace

void PrintTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows,
                std::ostream& out) {
  std::vector<std::vector<std::string>> shown;  // cells hold texts users typed: escaped
  shown.reserve(rows.size());
  for (const auto& r : rows) {
    shown.emplace_back();
    for (const auto& cell : r) shown.back().push_back(Printable(cell));
  }
  std::vector<size_t> width(header.size());
  for (size_t c = 0; c < header.size(); ++c) width[c] = Width(header[c]);
  for (const auto& r : shown) {
    for (size_t c = 0; c < r.size() && c < width.size(); ++c) width[c] = std::max(width[c], Width(r[c]));
  }
  auto line = [&](const std::vector<std::string>& cells) {
    for (size_t c = 0; c < header.size(); ++c) {
      const std::string& s = c < cells.size() ? cells[c] : "";
      out << s << std::string(width[c] - Width(s) + (c + 1 < header.size() ? 2 : 0), ' ');
    }
    out << "\n";
  };
  line(header);
  for (const auto& r : shown) line(r);
}

void PrintCsvOrTable(const std::vector<std::string>& header,
                     const std::vector<std::vector<std::string>>& rows, const std::string& format,
                     std::ostream& out) {
  if (format != "csv") {
    PrintTable(header, rows, out);
    return;
  }
  PrintCsvLine(header, out);
  for (const auto& r : rows) PrintCsvLine(r, out);
}

void PrintCsvLine(const std::vector<std::string>& cells, std::ostream& out) {
  for (size_t i = 0; i < cells.size(); ++i) out << (i ? "," : "") << CsvEscape(cells[i]);
  out << "\n";
}

}  // namespace tells
