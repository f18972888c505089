// Map files: any text is a game or a message naming the line.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "common/game/game.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto game = tells::Game::FromMap(text, "fuzz.txt");
  if (game.ok()) {
    // A game that parses is one the trainer can walk: every goal on the map.
    for (int g = 0; g < (*game)->num_goals(); ++g) {
      if ((*game)->goal_cell(g) < 0 || (*game)->goal_cell(g) >= (*game)->num_cells()) __builtin_trap();
    }
  }
  return 0;
}
