// engine/analysis: structural and mechanical analysis of a sphere packing (docs/analysis.md).
#pragma once

#include "engine/analysis/contacts.hpp"
#include "engine/analysis/packing_fraction.hpp"
#include "engine/analysis/radial.hpp"
#include "engine/analysis/region.hpp"
#include "engine/analysis/stress.hpp"
