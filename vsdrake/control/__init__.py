"""Control design (python-control), metrics and controller math (chapters 5-6)."""
