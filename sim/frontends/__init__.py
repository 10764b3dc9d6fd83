"""The front ends: the command line, the Python API and the Gymnasium environment."""
