#!/usr/bin/env bash
# Remake every file in samples/ (see samples/README.md). Run from the repository root.
set -euo pipefail
tpms-cad unitcell --type gyroid --porosity 0.7 -o samples/gyroid_p70_cell.step --preview samples/gyroid_p70_cell.png --quiet
tpms-cad mesh samples/gyroid_p70_cell.step -o samples/gyroid_p70_cell.inp
tpms-cad stl --type gyroid --porosity 0.7 --resolution 24 -o samples/gyroid_p70_cell.stl --quiet
tpms-cad stl --type diamond --porosity 0.6 --resolution 32 -o samples/diamond_p60_cell.stl --preview samples/diamond_p60_cell.png --quiet
tpms-cad report --type primitive --porosity 0.7 --json > samples/primitive_p70_report.json.tmp
mv samples/primitive_p70_report.json.tmp samples/primitive_p70_report.json
