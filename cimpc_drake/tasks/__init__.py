"""Robot-specific task definitions (reference motions, their guesses and checks)."""
