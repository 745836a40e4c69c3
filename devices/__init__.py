"""Device drivers behind one small lifecycle interface."""
