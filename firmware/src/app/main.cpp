#include "app/commands.hpp"

int main(int argc, char** argv) {
  return tagtruth::firmware::dispatch(argc, argv);
}
