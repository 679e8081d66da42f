#!/usr/bin/env bash
# Builds the browser frontend into backend/sheetgauge/static (placeholder until issue 7).
set -euo pipefail
exit 0
