"""Emulators, the paper reproduction, benchmarks and the vcan VM harness."""
