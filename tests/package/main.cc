// Uses one public API of each library through the installed package.
#include <cstdio>

#include <mpr/map/core/geodesy.h>
#include <mpr/match/descriptors/descriptor.h>

int main() {
  auto utm = mpr::map::ToUtm(65.0, 13.2);
  auto channel = mpr::match::ParseChannelName("gist/ir");
  if (!utm.ok() || !channel.ok()) return 1;
  std::printf("zone %d, channel %s\n", utm->zone, channel->ToString().c_str());
  return utm->zone == 33 && channel->ToString() == "gist/infrared" ? 0 : 1;
}
