"""Small command-line helpers for the shell scripts (this machine has no ``ros2`` CLI)."""
