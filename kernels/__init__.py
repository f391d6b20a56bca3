"""Warp kernels and the pure numerics behind them (no I/O, no plotting)."""
