"""Camera-location search (chapter 4)."""
