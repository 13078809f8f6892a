// The camera part of the composition root now lives in app/system.hpp. This header is
// kept only so that commands/cmd_calibrate.cpp builds until it takes its camera from
// app/system.hpp; delete it then.
#pragma once

#include "app/system.hpp"
