"""Command-line tools over the toolchain (simulation references, reports)."""
