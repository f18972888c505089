// Fixed-width tables and CSV, as every command prints them.
#pragma once

#include <ostream>
#include <string>
#include <vector>

namespace tells {

void PrintTable(const std::vector<std::string>& header, const std::vector<std::vector<std::string>>& rows,
                std::ostream& out);
// One line of CSV, cells escaped where they need it.
void PrintCsvLine(const std::vector<std::string>& cells, std::ostream& out);
// CSV when format is "csv", else the fixed-width table.
void PrintCsvOrTable(const std::vector<std::string>& header,
                     const std::vector<std::vector<std::string>>& rows, const std::string& format,
                     std::ostream& out);

// Numbers are printed with FormatNumber (common/base/strings.h): CSV keeps 6 significant
// digits (what a C++ stream writes by default), the table 4.
inline constexpr int kCsvDigits = 6;
inline constexpr int kTableDigits = 4;

}  // namespace tells
