#pragma once
#include "runtime/error.h"
