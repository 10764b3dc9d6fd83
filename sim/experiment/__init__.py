"""One run: scenarios and their settings, controllers, the closed loop, its trace and metrics."""
