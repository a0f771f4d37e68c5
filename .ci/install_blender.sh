#!/usr/bin/env bash
# Installs Debian's `blender` package when no `blender` is on PATH, for the end-to-end tests
# (tests/addon/test_e2e_blender.py), and Xvfb when no `xvfb-run` is, for the tests of the
# rendered viewport in Blender's window (tests/addon/test_viewport_window.py). Idempotent and
# quiet: prints one line per install, or apt's errors.
# Deliberately does not install python3-numpy: the add-on zip must work on a clean Debian
# Blender (system Python without numpy), and that is the case the test should exercise.
set -euo pipefail

want=""
command -v blender >/dev/null 2>&1 || want="blender"
command -v xvfb-run >/dev/null 2>&1 || want="$want xvfb xauth"
if [ -z "$want" ]; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install_blender: no blender and no apt-get; the end-to-end test will be skipped" >&2
    exit 0
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then
    if command -v sudo >/dev/null 2>&1; then SUDO="sudo -n"; else
        echo "install_blender: not root and no sudo; the end-to-end test will be skipped" >&2
        exit 0
    fi
fi
export DEBIAN_FRONTEND=noninteractive
log=$(mktemp)
trap 'rm -f "$log"' EXIT
# A failed install fails (exit 1): otherwise the end-to-end test would only skip, and a green
# run would hide that it never ran. A caller that accepts the skip can add `|| true`.
if ! { $SUDO apt-get update -qq && \
       $SUDO apt-get install -y -qq --no-install-recommends $want; } >"$log" 2>&1; then
    echo "install_blender: apt-get could not install$want:" >&2
    tail -n 20 "$log" >&2
    exit 1
fi
echo "install_blender: installed$want ($(blender --version 2>/dev/null | head -n 1))"
